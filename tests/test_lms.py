"""The LMS 2xx's timing and encoding (mssr_drake/lms.py): values per scan, the line's
rate, the sweep, interlacing, the range words."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mssr_drake.lms import (
    ABOVE_MAXIMUM,
    NO_ECHO,
    beam_angles,
    beam_time_offsets,
    decode_words,
    encode_ranges,
    frame_period,
    min_frame_period,
    sweep_pitch,
)
from mssr_drake.scenario import LaserScannerParams, ScenarioError, load_scenario


@pytest.mark.parametrize("fov, res, n", [(100, 1, 101), (100, 0.5, 201), (100, 0.25, 401),
                                         (180, 1, 181), (180, 0.5, 361)])
def test_values_per_scan(fov, res, n):
    angles = beam_angles(LaserScannerParams(field_of_view_deg=fov, angular_resolution_deg=res))
    assert angles.size == n
    assert math.degrees(angles[0]) == pytest.approx(90 - fov / 2)
    assert math.degrees(angles[-1]) == pytest.approx(90 + fov / 2)


def test_the_line_limits_the_scan_rate():
    p = LaserScannerParams(field_of_view_deg=180, angular_resolution_deg=1, baud_rate=38400)
    # 181 values: 372 bytes, 96.9 ms at 38400 baud: 8 mirror turns of 13.3 ms.
    assert min_frame_period(p) == pytest.approx(8 / 75)
    fast = LaserScannerParams(field_of_view_deg=180, angular_resolution_deg=1, baud_rate=500000)
    assert min_frame_period(fast) == pytest.approx(1 / 75)
    fine = LaserScannerParams(angular_resolution_deg=0.25, baud_rate=500000)
    assert min_frame_period(fine) == pytest.approx(4 / 75)  # four interlaced turns


def test_paper_sweep_and_an_impossible_one():
    p = LaserScannerParams()
    assert frame_period(p) == pytest.approx(10 / 80)  # §2.2: 81 frames in 10 s
    with pytest.raises(ScenarioError, match="81 frames in 1 s need a frame every 12.5 ms"):
        frame_period(LaserScannerParams(sweep_duration=1.0))


def test_variants_the_lms_does_not_offer_are_refused():
    with pytest.raises(ScenarioError, match="0.25° only with the 100° field"):
        load_scenario(scenario_text="scanner: {field_of_view_deg: 180, "
                                    "angular_resolution_deg: 0.25}")
    with pytest.raises(ScenarioError, match="not an LMS 2xx variant"):
        load_scenario(scenario_text="scanner: {angular_resolution_deg: 0.3}")


def test_beam_times_interlace():
    p = LaserScannerParams(angular_resolution_deg=0.25)
    offsets = beam_time_offsets(p)
    assert np.all(offsets <= 0) and offsets.min() >= -4 / 75
    # Neighbouring beams come from different revolutions, 1/75 s apart.
    assert offsets[1] - offsets[0] == pytest.approx(1 / 75
                                                    + math.radians(0.25) / (2 * math.pi * 75))


def test_pitch_profile():
    p = LaserScannerParams()
    assert math.degrees(sweep_pitch(p, 0.0, 0)) == pytest.approx(-5)
    assert math.degrees(sweep_pitch(p, 10.0, 80)) == pytest.approx(30)
    assert math.degrees(sweep_pitch(p, 5.0, 40)) == pytest.approx(12.5)
    assert math.degrees(sweep_pitch(p, 11.0, 88)) == pytest.approx(0.0)  # after the sweep
    c = LaserScannerParams(mode="continuous")
    assert math.degrees(sweep_pitch(c, 15.0, 120)) == pytest.approx(12.5)  # on the way down


def test_encoding_mm_error_codes_and_reflector_bits():
    p = LaserScannerParams()
    words, ranges, level = encode_ranges(np.array([1.23449, np.inf, 9.0, 2.0]),
                                         np.array([False, False, False, True]), p)
    assert words[0] == 1234 and ranges[0] == pytest.approx(1.234)
    assert words[1] == NO_ECHO and np.isnan(ranges[1])
    assert words[2] == ABOVE_MAXIMUM and np.isnan(ranges[2])
    assert words[3] == 2000 | (7 << 13) and level[3] == 7


@given(st.lists(st.floats(0.0, 8.0), min_size=1, max_size=50), st.integers(0, 7))
def test_decode_inverts_encode(values, lvl):
    p = LaserScannerParams(reflector_level=lvl)
    r = np.array(values)
    words, ranges, level = encode_ranges(r, np.ones(r.size, bool), p)
    back, flags = decode_words(words)
    np.testing.assert_allclose(back, ranges)
    np.testing.assert_array_equal(flags, level)
    np.testing.assert_allclose(ranges, np.round(r * 1000) / 1000)
