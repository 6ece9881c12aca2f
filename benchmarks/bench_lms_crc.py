"""Corrupted LMS 2xx frames that the CRC-16 lets through, and how many of them the host's
check (:func:`mssr_drake.lms.blind_corruptions`) stops (goal: none off by more than 5 cm in
10^5 frames at a bit error rate of 1e-4).

Real frames (the simulated LMS driving about the lab, the arch corridor and the table room,
180° at 1°, mm mode, with its range noise) are sent as B0 telegrams through a line that
flips each bit with probability ``--ber``, into the driver's
:class:`~mssr_drake.hw.lms2xx.TelegramStream` and :meth:`~mssr_drake.hw.lms2xx.ScanCheck.check`
as the hardware scanner runs them. Each frame the stream accepts is compared with the frame
that was sent: "wrong" is a beam the host kept that is more than 5 cm (a map cell) off.
Also counted: the real beams the check drops in the frames that came through unchanged.

    python benchmarks/bench_lms_crc.py [--frames 100000] [--ber 1e-4 1e-3]
"""

import argparse
import time

import numpy as np

from mssr_drake.hw import lms2xx as lms
from mssr_drake.lms import RANGE_MASK
from mssr_drake.scenario import LaserScannerParams
from mssr_drake.systems.station.scanner_math import sample_frames
from mssr_drake.world import load_robot_geometry, load_world, resolve_world_path

WORLDS = ("lab", "arch_corridor", "table_room")
WRONG_M = 0.05


def corrupt(data: bytes, ber: float, rng) -> bytes:
    """``data`` with each bit flipped with probability ``ber``."""
    n = rng.binomial(8 * len(data), ber)
    if n == 0:
        return data
    out = np.frombuffer(data, np.uint8).copy()
    bits = rng.choice(8 * len(data), n, replace=False)
    np.bitwise_xor.at(out, bits // 8, (1 << (bits % 8)).astype(np.uint8))
    return out.tobytes()


def run(frames, ber: float, rng, params) -> dict:
    counts = dict(sent=len(frames), accepted=0, rejected_by_check=0, wrong_crc_only=0,
                  wrong=0, beams_dropped_real=0, beams_real=0, worst_m=0.0, misses=[])
    stream = lms.TelegramStream(replies=True)
    checker = lms.ScanCheck(params)
    sent = []
    for words in frames:
        sent = (sent + [words])[-8:]
        telegram = lms.measured_values_reply(words)
        for item in stream.feed(corrupt(telegram, ber, rng)):
            if not (isinstance(item, lms.Telegram) and item.command == lms.REPLY_MEASURED):
                continue
            try:
                values = lms.decode_measured_values(item)
            except lms.LmsProtocolError:
                continue
            got = values.words
            # the frame it came from: of the last eight sent (a corrupted length can hold a
            # few back), the one it differs from in the fewest words
            diff = [np.count_nonzero(got != s) if len(s) == len(got) else np.inf for s in sent]
            truth = sent[int(np.argmin(diff))]
            ranges, flags, reason = checker.check(values)
            if reason is not None:
                counts["rejected_by_check"] += 1
                continue
            counts["accepted"] += 1
            true_ranges = lms.MeasuredValues(words=truth, unit=lms.UNIT_MM).ranges_m()
            raw = values.ranges_m()
            off_raw = np.abs(np.nan_to_num(raw, nan=-1.0) - np.nan_to_num(true_ranges, nan=-1.0))
            off = np.where(np.isnan(ranges), 0.0, np.abs(np.nan_to_num(ranges, nan=-1.0)
                                                         - np.nan_to_num(true_ranges, nan=-1.0)))
            counts["wrong_crc_only"] += bool(off_raw.max() > WRONG_M)
            counts["wrong"] += bool(off.max() > WRONG_M)
            if off.max() > WRONG_M:          # (the beams about each one kept wrong, in mm)
                for j in np.flatnonzero(off > WRONG_M):
                    window = slice(max(j - 3, 0), j + 4)
                    counts["misses"].append((int(j), (truth[window] & RANGE_MASK).tolist(),
                                             (got[window] & RANGE_MASK).tolist()))
            counts["worst_m"] = max(counts["worst_m"], float(off.max()))
            if np.array_equal(got, truth):
                counts["beams_real"] += len(got)
                counts["beams_dropped_real"] += int(np.sum(np.isnan(ranges) & ~np.isnan(raw)))
    return counts


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=100_000)
    parser.add_argument("--ber", type=float, nargs="+", default=[1e-4, 1e-3])
    parser.add_argument("--real", type=int, default=2000, help="real frames made per world")
    parser.add_argument("--show", type=int, default=5, help="beams kept wrong to print")
    args = parser.parse_args(argv)
    params = LaserScannerParams(field_of_view_deg=180.0)
    geometry = load_robot_geometry()
    rng = np.random.default_rng(0)
    start = time.perf_counter()
    real = np.concatenate([sample_frames(load_world(resolve_world_path(w)), params, geometry,
                                         args.real, rng) for w in WORLDS])
    print(f"{len(real)} real frames in {time.perf_counter() - start:.0f} s "
          f"({', '.join(WORLDS)}; 181 beams, mm mode)")
    for ber in args.ber:
        start = time.perf_counter()
        frames = real[np.arange(args.frames) % len(real)]
        c = run(frames, ber, np.random.default_rng(1), params)
        print(f"BER {ber:g}: {c['sent']} frames sent, {c['accepted']} accepted, "
              f"{c['rejected_by_check']} refused by the check; off by > {WRONG_M * 100:g} cm: "
              f"{c['wrong_crc_only']} with the CRC alone, {c['wrong']} after the check "
              f"(worst kept {c['worst_m'] * 100:.1f} cm) — goal at 1e-4: none "
              f"({'met' if ber != 1e-4 or c['wrong'] == 0 else 'NOT met'}); real beams dropped: "
              f"{c['beams_dropped_real']} of {c['beams_real']} "
              f"({100 * c['beams_dropped_real'] / max(c['beams_real'], 1):.2f}%) "
              f"[{time.perf_counter() - start:.0f} s]")
        for beam, sent, kept in c["misses"][:args.show]:
            print(f"  kept wrong: beam {beam}: sent {sent}, kept {kept}")


if __name__ == "__main__":
    main()
