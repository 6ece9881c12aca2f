"""LMS 2xx B0 decoding throughput against the 500 kbaud line (goal: at least 100x it).

A stream of B0 telegrams (181 and 401 values, mm mode, flag bits) fed to the
:class:`~mssr_drake.hw.lms2xx.TelegramStream` in 4 KiB reads, every telegram's
values decoded to ranges; the line carries 500 000 / 10 = 50 000 bytes/s.

    python benchmarks/bench_lms_codec.py
"""

import time

import numpy as np

from mssr_drake.hw import lms2xx as lms

LINE_BYTES_PER_S = 500_000 / 10


def main():
    rng = np.random.default_rng(0)
    for values in (181, 401):
        frames = [lms.measured_values_reply(rng.integers(0, 0x1FF7, values) | (rng.integers(
            0, 8, values) << 13)) for _ in range(200)]
        data = b"".join(frames) * 5
        best = 0.0
        for _ in range(5):
            stream = lms.TelegramStream()
            start = time.perf_counter()
            n = 0
            for i in range(0, len(data), 4096):
                for t in stream.feed(data[i:i + 4096]):
                    lms.decode_measured_values(t).ranges_m()
                    n += 1
            rate = len(data) / (time.perf_counter() - start)
            best = max(best, rate)
        assert n == 1000
        print(f"{values} values: {best / 1e6:.2f} MB/s decoded = {best / LINE_BYTES_PER_S:.0f}x "
              f"the 500 kbaud line (goal >= 100x: {'met' if best >= 100 * LINE_BYTES_PER_S else 'NOT met'})")


if __name__ == "__main__":
    main()
