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
    level = np.where(valid & np.asarray(reflective, bool), params.reflector_level, 0).astype(np.uint16)
    words = np.where(no_echo, NO_ECHO, np.where(above, ABOVE_MAXIMUM, mm | (level << FLAG_SHIFT)))
    ranges = np.where(valid, mm / 1000.0, np.nan)
    return words.astype(np.uint16), ranges, level.astype(np.uint8)


def decode_words(words):
    """B0 words (8 m mode, mm) -> (ranges [m], NaN for error codes; flag bits 13–15)."""
    words = np.asarray(words, np.uint16)
    distance = words & RANGE_MASK
    error = distance >= ABOVE_MAXIMUM
    return np.where(error, np.nan, distance / 1000.0), np.where(error, 0, words >> FLAG_SHIFT)
