"""Every device codec's decoding against its own line rate (issue 13 part 5).

Each codec is fed a long recorded-style byte stream of what its device sends, in the
reads a driver makes (4 KiB), and decodes it to values as the driver does; the rate
is bytes decoded per second over the bytes the line carries per second (8N1: 10 bits
a byte, the USB-I2C adapter's 8N2: 11). Goal: the LMS 2xx's B0 scans at least 1000× the
500 kbaud line (the fastest line on the robot); the others are reported with theirs.
Best of several interleaved rounds (the machine is noisy).

    python benchmarks/bench_lms_codec.py
"""

import time

import numpy as np

from mssr_drake.hw import hmr3000, maestro, pixy, roboteq, srf08
from mssr_drake.hw import lms2xx as lms

ROUNDS = 7
CHUNK = 4096


def _lms(values: int):
    rng = np.random.default_rng(values)
    words = [rng.integers(0, 0x1FF7, values) | (rng.integers(0, 8, values) << 13)
             for _ in range(200)]
    data = b"".join(lms.measured_values_reply(w) for w in words) * 5

    def decode():
        stream, n = lms.TelegramStream(), 0
        for i in range(0, len(data), CHUNK):
            for t in stream.feed(data[i:i + CHUNK]):
                lms.decode_measured_values(t).ranges_m()
                n += 1
        assert n == 1000
    return data, decode


def _streamed(data: bytes, make_stream, expected: int):
    """(data, its decoding): a fresh ``make_stream()`` fed ``data`` in driver-sized reads,
    at least ``expected`` items out."""
    def decode():
        stream, n = make_stream(), 0
        for i in range(0, len(data), CHUNK):
            n += len(stream.feed(data[i:i + CHUNK]))
        assert n >= expected
    return data, decode


def _roboteq():
    # a period's traffic with echo off: the two commands' + and the counts
    lines = [b"+\r+\r" + roboteq.encode_reply("C", [12000 + 37 * k, -11750 - 41 * k])
             for k in range(2000)]
    return _streamed(b"".join(lines), roboteq.ReplyStream, 6000)


def _hmr3000():
    data = b"".join(hmr3000.thpr_sentence(0.1 * k % 360.0, 1.5, -0.3) for k in range(5000))
    return _streamed(data, hmr3000.CompassStream, 5000)


def _srf08():
    ranges = np.random.default_rng(3).integers(1, 1101, 20000)
    data = b"".join(int(cm).to_bytes(2, "big") for cm in ranges)

    def decode():
        n = 0
        for i in range(0, len(data), 2):
            srf08.decode_range(data[i:i + 2])
            n += 1
        assert n == 20000
    return data, decode


def _maestro():
    # each period's answers: Get Position (2 bytes) and Get Errors (2 bytes)
    positions = np.random.default_rng(4).integers(4000, 8000, 10000)
    data = b"".join(int(p).to_bytes(2, "little") + bytes(2) for p in positions)

    def decode():
        n = 0
        for i in range(0, len(data), 4):
            maestro.decode_position(data[i:i + 2])
            maestro.decode_errors(data[i + 2:i + 4])
            n += 1
        assert n == 10000
    return data, decode


def _pixy():
    frames = []
    for k in range(2000):
        blocks = [pixy.Block(1 + k % 7, 20 + k % 280, 100, 10, 12),
                  pixy.Block(2, 160, 50 + k % 100, 8, 6)]
        frames.append(pixy.encode_frame(blocks) + bytes(4))     # and the idle zero words
    # (the last frame ends only at the next frame's start: one frame less may come out)
    return _streamed(b"".join(frames), pixy.PixyStream, 1999)


#: (name, line [bytes/s], the codec's stream and its decoding, goal [× the line] or None)
CODECS = [
    ("LMS 2xx B0, 181 values", 500_000 / 10, lambda: _lms(181), 1000),
    ("LMS 2xx B0, 401 values", 500_000 / 10, lambda: _lms(401), 1000),
    ("Roboteq ?C answers", 115_200 / 10, _roboteq, None),
    ("Maestro position, errors", 115_200 / 10, _maestro, None),
    ("HMR3000 HPR sentences", 19_200 / 10, _hmr3000, None),
    ("SRF08 ranges (USB-I2C)", 19_200 / 11, _srf08, None),
    ("Pixy frames", 19_200 / 10, _pixy, None),
]


def main():
    cases = [(name, line, *make(), goal) for name, line, make, goal in CODECS]
    best = {name: 0.0 for name, *_ in cases}
    for _ in range(ROUNDS):
        for name, _line, data, decode, _goal in cases:
            start = time.perf_counter()
            decode()
            best[name] = max(best[name], len(data) / (time.perf_counter() - start))
    print(f"{'codec':26s} {'line [kB/s]':>11s} {'decoded [MB/s]':>15s} {'× the line':>11s}")
    for name, line, _data, _decode, goal in cases:
        ratio = best[name] / line
        verdict = ("" if goal is None
                   else f"  (goal >= {goal}x: {'met' if ratio >= goal else 'NOT met'})")
        print(f"{name:26s} {line / 1e3:11.2f} {best[name] / 1e6:15.2f} {ratio:11.0f}{verdict}")


if __name__ == "__main__":
    main()
