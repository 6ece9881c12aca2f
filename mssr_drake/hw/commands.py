"""``mssr hw probe`` and ``mssr hw emulate``: check one device, or stand in for one."""

import math
import time
from pathlib import Path

import numpy as np

from mssr_drake.results import write_csv, write_json

DEVICES = ("lms", "tilt", "base", "compass", "sonar", "camera")


class ProbeError(RuntimeError):
    """A device that did not answer as it should."""


def _read_until(poll, count: int, timeout: float):
    rows, deadline = [], time.monotonic() + timeout
    while len(rows) < count and time.monotonic() < deadline:
        rows += poll()
        time.sleep(0.005)
    return rows[:count]


def probe(device: str, port: str, *, count: int = 10, out: Path | None = None,
          timeout: float = 10.0, baud: int | None = None) -> dict:
    """Reads ``count`` readings from ``device`` on ``port``; writes probe.csv and
    summary.json into ``out``; returns the summary. Raises ProbeError if it cannot."""
    from mssr_drake.hw import hmr3000, lms2xx, maestro, pixy, roboteq, srf08
    from mssr_drake.hw.link import SerialLink

    link = SerialLink(port, baudrate=baud or {"lms": 9600, "base": 115200, "tilt": 115200}
                      .get(device, 19200))
    if not link.open():
        raise ProbeError(f"{device}: cannot open {port}")
    t0 = time.monotonic()
    now = lambda: time.monotonic() - t0  # noqa: E731
    columns: dict
    try:
        if device == "lms":
            driver = lms2xx.Lms2xxDriver(link)
            try:
                driver.start()
            except lms2xx.LmsProtocolError as e:
                raise ProbeError(f"lms: {e}") from None
            scans = _read_until(lambda: [(now(), s) for s in driver.poll()], count, timeout)
            driver.stop()
            ranges = np.array([s.ranges_m() for _, s in scans]) if scans else np.zeros((0, 0))
            columns = {"t": [t for t, _ in scans],
                       **{f"range_{j}": ranges[:, j] for j in range(ranges.shape[1])}}
            extra = {"type": driver.type_string, "values_per_scan": int(ranges.shape[1]),
                     "stream": vars(driver.stream.counters)}
        elif device == "compass":
            driver = hmr3000.Hmr3000Driver(link)
            rows = _read_until(lambda: [(now(), r) for r in driver.poll()], count, timeout)
            columns = {"t": [t for t, _ in rows],
                       "heading_deg": [r.heading_deg for _, r in rows],
                       "pitch_deg": [r.pitch_deg for _, r in rows],
                       "roll_deg": [r.roll_deg for _, r in rows],
                       "alarm": [float(r.alarm) for _, r in rows]}
            extra = {"bad_sentences": driver.stream.errors}
        elif device == "camera":
            driver = pixy.PixyDriver(link)
            rows = _read_until(lambda: [(now(), b) for f in driver.poll() for b in f], count,
                               timeout)
            columns = {"t": [t for t, _ in rows], **{k: [getattr(b, k) for _, b in rows]
                                                     for k in ("signature", "x", "y", "width",
                                                               "height")}}
            extra = {"bad_checksums": driver.stream.bad_checksum}
        elif device == "sonar":
            driver = srf08.Srf08RingDriver(link)

            def poll_sonar():
                driver.step()
                time.sleep(0.07)
                return [(now(), k, r) for k, r in driver.poll()]
            rows = _read_until(poll_sonar, count, timeout)
            columns = {"t": [t for t, _, _ in rows], "ranger": [k for _, k, _ in rows],
                       "range_m": [r for _, _, r in rows]}
            extra = {"addresses": [f"0x{a:02X}" for a in driver.addresses]}
        elif device == "base":
            driver = roboteq.RoboteqDriver(link)

            def poll_base():
                driver.command(0.0, 0.0)           # a probe never moves the robot
                time.sleep(0.02)
                fresh = driver.poll(now())
                return [fresh] if fresh else []
            rows = _read_until(poll_base, count, timeout)
            columns = {"t": [r[0] for r in rows], "counts_right": [r[1] for r in rows],
                       "counts_left": [r[2] for r in rows]}
            extra = {"refused": driver.refused}
        elif device == "tilt":
            driver = maestro.MaestroDriver(link)

            def poll_tilt():
                link.write(maestro.get_position(driver.channel))
                time.sleep(0.02)
                p = driver.poll()
                return [] if p is None else [(now(), p)]
            rows = _read_until(poll_tilt, count, timeout)
            columns = {"t": [t for t, _ in rows], "pitch_deg": [math.degrees(p) for _, p in rows]}
            extra = {}
        else:
            raise ProbeError(f"no device {device!r} (one of {', '.join(DEVICES)})")
    finally:
        link.close()
    n = len(columns["t"])
    summary = {"device": device, "port": port, "readings": n, "requested": count, **extra}
    if out is not None:
        out = Path(out)
        if n:
            write_csv(out / "probe.csv", columns)
        summary["files"] = ["probe.csv"] if n else []
        write_json(out / "summary.json", summary)
    if n < count:
        raise ProbeError(f"{device} on {port}: {n} of {count} readings in {timeout:g} s")
    return summary


def make_emulator(device: str):
    """An emulator of ``device`` with fixed, plausible readings (not started)."""
    from mssr_drake.hw import pixy
    from mssr_drake.hw.emulators.hmr3000 import Hmr3000Emulator
    from mssr_drake.hw.emulators.lms2xx import Lms2xxEmulator
    from mssr_drake.hw.emulators.maestro import MaestroEmulator
    from mssr_drake.hw.emulators.pixy import PixyEmulator
    from mssr_drake.hw.emulators.roboteq import RoboteqEmulator
    from mssr_drake.hw.emulators.srf08 import Srf08Emulator

    factories = {
        "lms": lambda: Lms2xxEmulator(scan_words=lambda n: np.full(n, 3000, np.uint16)),
        "tilt": MaestroEmulator, "base": RoboteqEmulator,
        "compass": lambda: Hmr3000Emulator(heading_deg=lambda: 90.0),
        "sonar": lambda: Srf08Emulator(range_m=lambda a: 2.0),
        "camera": lambda: PixyEmulator(blocks=lambda: [pixy.Block(1, 160, 100, 10, 10)]),
    }
    if device not in factories:
        raise ProbeError(f"no device {device!r} (one of {', '.join(DEVICES)})")
    return factories[device]()
