"""The SICK LMS 2xx on its tilting mount, as its data sheet defines it (docs/devices.md;
the paper's §2.1).

What the simulated scanner, the hardware driver and its emulator, and the navigation
stages that read the frames all agree on:

- a field of 100° (40° … 140°) or 180° (0° … 180°), 0° being the scanner's
  right and 90° straight ahead; 1°, 0.5° or 0.25° (0.25° only at 100°);
- the mirror turns at 75 Hz; a finer resolution interlaces 2 or 4
  revolutions, each beam measured at its own time within them;
- the serial line limits the scan rate (a B0 telegram of n values is 10 + 2n
  bytes of 10 bits);
- the 8 m mm mode: ranges in whole millimetres; a beam that meets nothing is the
  error code 0x1FFF (no echo), one that meets something beyond the maximum
  0x1FF7, never a range; a return from a reflective surface carries the
  reflector level in bits 13–15;
- the mount's pitch follows the sweep profile (−5° … +30° over the paper's 81
  frames in 10 s) or stays fixed.
"""

import math

import numpy as np

from mssr_drake.scenario import LaserScannerParams, ScenarioError

MIRROR_HZ = 75.0                 # the LMS 2xx mirror's rotation rate
NO_ECHO = 0x1FFF                 # B0 error codes (8 m mode, mm units)
DAZZLE = 0x1FFE
ABOVE_MAXIMUM = 0x1FF7
RANGE_MASK = 0x1FFF
FLAG_SHIFT = 13


def beam_angles(params: LaserScannerParams) -> np.ndarray:
    """The beams' LMS angles [rad], increasing: 40°…140° (100° field) or 0°…180°."""
    fov, res = params.field_of_view_deg, params.angular_resolution_deg
    n = int(round(fov / res)) + 1
    start = 90.0 - fov / 2
    return np.radians(start + res * np.arange(n))


def revolutions(params: LaserScannerParams) -> int:
    """Mirror revolutions per frame: 1 at 1°, 2 at 0.5°, 4 at 0.25° (interlaced)."""
    return int(round(1.0 / params.angular_resolution_deg))


def telegram_bytes(values: int) -> int:
    """Bytes of one B0 telegram: STX ADR LEN(2) CMD INFO(2) 2·n STATUS CRC(2)."""
    return 10 + 2 * values


def min_frame_period(params: LaserScannerParams) -> float:
    """The shortest time between frames [s]: the mirror's, or the line's if slower.

    The scanner sends the latest complete frame when the line is free, so the
    period is a whole number of frame acquisitions.
    """
    acquisition = revolutions(params) / MIRROR_HZ
    line = telegram_bytes(beam_angles(params).size) * 10 / params.baud_rate
    return acquisition * math.ceil(line / acquisition - 1e-9)


def frame_period(params: LaserScannerParams) -> float:
    """The period of the scanner's updates [s] for its mode; refuses an impossible one."""
    shortest = min_frame_period(params)
    if params.mode == "fixed":
        return shortest
    period = params.sweep_duration / (params.sweep_frames - 1)
    if period < shortest - 1e-12:
        raise ScenarioError(
            f"scanner: {params.sweep_frames} frames in {params.sweep_duration:g} s need a frame "
            f"every {period * 1000:.1f} ms, but at {params.baud_rate} baud a "
            f"{beam_angles(params).size}-value frame comes at best every {shortest * 1000:.1f} ms")
    return period


def beam_time_offsets(params: LaserScannerParams) -> np.ndarray:
    """Each beam's time relative to its frame's completion [s] (all ≤ 0).

    Revolution r of the R interlaced ones measures the beams j ≡ r (mod R);
    within a revolution the mirror passes angle a at a / (2π · 75 Hz).
    """
    angles = beam_angles(params)
    R = revolutions(params)
    r = np.arange(angles.size) % R
    return (r + angles / (2 * np.pi)) / MIRROR_HZ - R / MIRROR_HZ


def sweep_pitch(params: LaserScannerParams, t, frame_index):
    """The mount's pitch [rad] at times ``t`` of frame ``frame_index``.

    "sweep": a ramp from pitch_min to pitch_max over the sweep's frames, then
    fixed_pitch; "continuous": up and down ramps; "fixed": fixed_pitch.
    """
    t = np.asarray(t, float)
    lo, hi = math.radians(params.pitch_min_deg), math.radians(params.pitch_max_deg)
    fixed = math.radians(params.fixed_pitch_deg)
    if params.mode == "fixed":
        return np.full(t.shape, fixed)
    T = params.sweep_duration
    u = (t - params.sweep_start_time) / T
    if params.mode == "sweep":
        if frame_index >= params.sweep_frames:
            return np.full(t.shape, fixed)
        return lo + (hi - lo) * np.clip(u, 0.0, 1.0)
    phase = np.mod(u, 2.0)  # continuous: up in [0, 1), down in [1, 2)
    return lo + (hi - lo) * np.where(phase < 1.0, phase, 2.0 - phase)


def encode_ranges(true_range, reflective, params: LaserScannerParams, *, noise=None, bias=0.0):
    """True ranges [m] (inf where nothing was hit) -> (B0 words, ranges [m], reflector levels).

    The measured range is the true one plus the systematic ``bias`` and the
    statistical ``noise`` (both [m]), rounded to whole millimetres. Error
    codes give NaN ranges.
    """
    true_range = np.asarray(true_range, float)
    measured = true_range + bias + (0.0 if noise is None else np.asarray(noise, float))
    mm = np.round(measured * 1000.0)
    no_echo = ~np.isfinite(true_range)
    above = ~no_echo & ((true_range > params.max_range) | (measured > params.max_range)
                        | (mm >= ABOVE_MAXIMUM))
    valid = ~no_echo & ~above
    mm = np.clip(np.where(valid, mm, 0), 0, ABOVE_MAXIMUM - 1).astype(np.uint16)
    level = np.where(valid & np.asarray(reflective, bool),
                     params.reflector_level, 0).astype(np.uint16)
    words = np.where(no_echo, NO_ECHO, np.where(above, ABOVE_MAXIMUM, mm | (level << FLAG_SHIFT)))
    ranges = np.where(valid, mm / 1000.0, np.nan)
    return words.astype(np.uint16), ranges, level.astype(np.uint8)


def decode_words(words):
    """B0 words (8 m mode, mm) -> (ranges [m], NaN for error codes; flag bits 13–15)."""
    words = np.asarray(words, np.uint16)
    return WORD_RANGE_M[words], _WORD_FLAGS[words]


def word_ranges(words) -> np.ndarray:
    """The ranges [m] of B0 words (8 m mode, mm): :func:`decode_words`' first half."""
    return WORD_RANGE_M[np.asarray(words, np.uint16)]


def _word_tables():
    """Every 16-bit word's range [m] and flag bits (:func:`decode_words` is two look-ups)."""
    words = np.arange(1 << 16, dtype=np.uint16)
    distance = words & RANGE_MASK
    error = distance >= ABOVE_MAXIMUM
    return (np.where(error, np.nan, distance / 1000.0),
            np.where(error, 0, words >> FLAG_SHIFT).astype(np.uint16))


#: Every 16-bit word's range [m] (NaN for the codes) and flag bits: look-up tables.
WORD_RANGE_M, _WORD_FLAGS = _word_tables()


#: What a corruption the LMS 2xx CRC-16 cannot see does to a range word. The CRC misses two
#: flipped bits p of one byte and p + k of the byte k later (k = 1 … 7: 9, 18, … 63 bits apart
#: on the line), and only those among two-bit errors (benchmarks/bench_lms_crc.py counts them):
#: in the range words that is one changed bit in each of two words up to four beams apart,
#: or the bits p and p + 9 of one word (its low byte's p, its high byte's p + 1).
BLIND_CHANGES = np.array([1 << a for a in range(FLAG_SHIFT)]
                         + [(1 << p) | (1 << (p + 9)) for p in range(FLAG_SHIFT - 9)], np.int64)


def blind_corruptions(words, *, isolation: float, previous=None) -> np.ndarray:
    """The beams of one frame (a bool mask) that a corruption the CRC cannot see explains.

    Each beam's range is predicted from its neighbours: either one, their mean, and the
    line through the two on either side (a surface seen at a slant). A beam is suspect when
    it fits none of them within ``isolation`` [m] (or stands between error codes), and one
    of :data:`BLIND_CHANGES` would make it fit one (or make it an error code beside one).
    A real surface seldom makes such a beam: ranges are continuous along a surface, and a
    lone beam (a thin post, a mixed pixel at an edge) is suspect only when its step to a
    neighbour happens to be one bit's worth; such a beam is lost for that frame, which costs
    less than a phantom obstacle 0.5–4 m away. A lone beam whose reflector bits differ from
    both neighbours' is a post seen alone, never suspect (the EKF's gate judges its range).
    With the ``previous`` frame's words, a beam that fits one of that frame's three beams
    about it is not alone either: a real lone beam (a thin post) is there in the frame before
    too; a corruption is not.
    """
    words = np.asarray(words, np.uint16)
    d = (words & RANGE_MASK).astype(np.int64)
    n = d.size
    if n < 3:
        return np.zeros(n, bool)
    tol = isolation * 1000.0                         # [mm], as the words
    valid = d < ABOVE_MAXIMUM
    pad = np.r_[0, 0, 0, d, 0, 0, 0]
    ok = np.r_[False, False, False, valid, False, False, False]
    there = np.r_[False, False, False, np.ones(n, bool), False, False, False]
    k = np.arange(n) + 3
    left, right = pad[k - 1], pad[k + 1]
    step = np.abs(left - right)
    # (prediction, usable, tolerance [mm]): a slant's curvature widens the lines' tolerance
    rows = [(left, ok[k - 1], np.full(n, tol)), (right, ok[k + 1], np.full(n, tol)),
            ((left + right) / 2.0, ok[k - 1] & ok[k + 1] & (step <= 8 * tol), tol + step / 8)]
    for near, far, farther in ((k - 1, k - 2, k - 3), (k + 1, k + 2, k + 3)):
        # (the curve of the three beams on that side, where there are three; bounded: a line
        # through an edge, or through a corrupted beam, is not to fit anything)
        bend = np.where(ok[farther], np.abs(pad[near] - 2 * pad[far] + pad[farther]), 0)
        rows.append((2.0 * pad[near] - pad[far], ok[near] & ok[far],
                     tol + np.minimum(np.abs(pad[near] - pad[far]) / 4 + bend, 40 * tol)))
    if previous is not None and len(previous) == n:
        before = (np.asarray(previous, np.uint16) & RANGE_MASK).astype(np.int64)
        before_pad, before_ok = np.r_[0, before, 0], np.r_[False, before < ABOVE_MAXIMUM, False]
        for shift in (-1, 0, 1):
            rows.append((before_pad[k - 2 + shift], before_ok[k - 2 + shift], np.full(n, tol)))
    predictions, usable, tolerance = (np.stack(c, 1) for c in zip(*rows))
    code_beside = (there[k - 1] & ~ok[k - 1]) | (there[k + 1] & ~ok[k + 1])

    def fits(value):                                 # (n, m) values -> (n, m)
        return (usable[:, None, :] & (np.abs(value[:, :, None] - predictions[:, None, :])
                                      <= tolerance[:, None, :])).any(axis=2)

    flags = words >> FLAG_SHIFT
    fpad = np.r_[flags[:1], flags, flags[-1:]]
    post = (flags != 0) & (flags != fpad[:-2]) & (flags != fpad[2:])
    alone = valid & ~post & ~fits(d[:, None])[:, 0] & (usable.any(axis=1) | code_beside)
    # Any change may have made a code a range; changes below twice the tolerance are not
    # told from the surface's own shape.
    candidates = d[:, None] ^ BLIND_CHANGES[None, :]
    big = BLIND_CHANGES >= 2 * tol
    explained = (candidates >= ABOVE_MAXIMUM) & code_beside[:, None]
    explained[:, big] |= (candidates[:, big] < ABOVE_MAXIMUM) & fits(candidates[:, big])
    return alone & explained.any(axis=1)
