"""``mssr hw probe`` and ``mssr hw emulate``: check one device, or stand in for one."""

import time
from pathlib import Path

import numpy as np

from mssr_drake.errors import MssrError
from mssr_drake.results import write_csv, write_json
from mssr_drake.scenario import DEVICE_NAMES, HardwareParams


class ProbeError(MssrError, RuntimeError):
    """A device that did not answer as it should (``mssr hw probe`` exits 1)."""


class PortError(MssrError, OSError):
    """A port that cannot be opened: a mistake in the command (exit 2), not the device's."""


def _read_until(poll, count: int, timeout: float, *, label: str = "probe"):
    """Up to ``count`` readings from ``poll()`` within ``timeout`` [s], with a progress bar
    of the readings when progress is shown."""
    from mssr_drake.progress import ProgressBar, progress_shown

    rows, deadline = [], time.monotonic() + timeout
    bar = ProgressBar(count, label=label, unit="readings") if progress_shown() else None
    try:
        while len(rows) < count and time.monotonic() < deadline:
            rows += poll()
            if bar is not None:
                bar.update(min(len(rows), count))
            time.sleep(0.005)
    finally:
        if bar is not None:
            if len(rows) >= count:
                bar.close("")
            else:
                bar.discard()         # (the probe's error, one line, says it timed out)
    return rows[:count]


def probe(device: str, port: str, *, count: int = 10, out: Path | None = None,
          timeout: float = 10.0, baud: int | None = None) -> dict:
    """Reads ``count`` readings from ``device`` on ``port`` (at ``baud``, default the rate the
    hardware station opens it at); writes probe.csv and summary.json into ``out``; returns
    the summary. Raises ProbeError if it cannot."""
    from mssr_drake.hw.link import SerialLink

    spec = probes().get(device)
    if spec is None:
        raise ProbeError(f"no device {device!r} (one of {', '.join(DEVICE_NAMES)})")
    link = SerialLink(port, baudrate=baud or spec.baud(HardwareParams()),
                      stopbits=spec.stopbits)
    if not link.open():
        raise PortError(f"{device}: cannot open {port} (is it the device's port, and free?)")
    t0 = time.monotonic()
    try:
        try:
            session = spec.open(link, lambda: time.monotonic() - t0)
        except MssrError as e:
            raise ProbeError(f"{device}: {e}") from None
        rows = _read_until(session.poll, count, timeout, label=f"probe {device}")
        session.close()
        extra = session.summary()
    finally:
        link.close()
    columns = {name: [row[name] for row in rows] for name in (rows[0] if rows else {"t": 0})}
    n = len(rows)
    summary = {"device": device, "port": port, "readings": n, "requested": count, **extra}
    if out is not None:
        out = Path(out)
        if n:
            write_csv(out / "probe.csv", columns)
        summary["files"] = ["probe.csv"] if n else []
        write_json(out / "summary.json", summary)
    if n < count:
        why = extra.get("not_the_device")
        raise ProbeError(f"{device} on {port}: {n} of {count} readings in {timeout:g} s"
                         + (f": {why}" if why else ""))
    return summary


def probes() -> dict:
    """The devices' probe descriptors (each device module's ``PROBE``), by device name."""
    from mssr_drake.hw import hmr3000, lms2xx, maestro, pixy, roboteq, srf08

    specs = [m.PROBE for m in (lms2xx, maestro, roboteq, hmr3000, srf08, pixy)]
    return {spec.device: spec for spec in specs}


def make_emulator(device: str):
    """An emulator of ``device`` with fixed, plausible readings (not started)."""
    from mssr_drake.hw import pixy
    from mssr_drake.hw.hmr3000.emulator import Hmr3000Emulator
    from mssr_drake.hw.lms2xx.emulator import Lms2xxEmulator
    from mssr_drake.hw.maestro.emulator import MaestroEmulator
    from mssr_drake.hw.pixy.emulator import PixyEmulator
    from mssr_drake.hw.roboteq.emulator import RoboteqEmulator
    from mssr_drake.hw.srf08.emulator import Srf08Emulator

    factories = {
        "lms": lambda: Lms2xxEmulator(scan_words=lambda n: np.full(n, 3000, np.uint16)),
        "tilt": MaestroEmulator, "base": RoboteqEmulator,
        "compass": lambda: Hmr3000Emulator(heading_deg=lambda: 90.0),
        "sonar": lambda: Srf08Emulator(range_m=lambda a: 2.0),
        "camera": lambda: PixyEmulator(blocks=lambda: [pixy.Block(1, 160, 100, 10, 10)]),
    }
    if device not in factories:
        raise ProbeError(f"no device {device!r} (one of {', '.join(DEVICE_NAMES)})")
    return factories[device]()
