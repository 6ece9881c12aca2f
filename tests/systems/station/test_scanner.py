import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from pydrake.systems.analysis import Simulator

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
from mssr_drake.messages import LaserScan
from mssr_drake.scenario import LaserScannerParams, ScenarioError, load_scenario
from mssr_drake.systems.station.scanner import TiltingLaserScanner
from mssr_drake.world import load_robot_geometry, load_world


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


def _scan_once(world_sdf, pose, params, t=0.5):
    world = load_world(world_sdf)
    scanner = TiltingLaserScanner(world=world, geometry=load_robot_geometry(), params=params)
    context = scanner.CreateDefaultContext()
    scanner.get_base_pose_input_port().FixValue(context, pose)
    simulator = Simulator(scanner, context)
    simulator.AdvanceTo(t)
    return scanner.GetOutputPort("scan").Eval(context), scanner


def test_eq1_a_down_pitched_beam_meets_the_floor(tmp_path):
    f = tmp_path / "floor.sdf"
    f.write_text('<?xml version="1.0"?><sdf version="1.9"><world name="w"><model name="floor">'
                 '<static>true</static><link name="floor"><collision name="floor"><pose>0 0 -0.05 '
                 '0 0 0</pose><geometry><box><size>40 40 0.1</size></box></geometry></collision>'
                 '</link></model></world></sdf>')
    params = LaserScannerParams(mode="fixed", fixed_pitch_deg=-5.0, range_bias_bound=0.0)
    scan, _ = _scan_once(f, [0.0, 0.0, 0.0], params)
    geometry = load_robot_geometry()
    _, p_BL = geometry.laser_pose_in_base(math.radians(-5))
    h = p_BL[0, 2]
    ahead = np.argmin(np.abs(scan.angles - math.pi / 2))
    # Eq. 1: y = h / tan α, i.e. a range of h / sin α along the beam.
    assert scan.ranges[ahead] == pytest.approx(h / math.sin(math.radians(5)), abs=6e-4)
    assert h == pytest.approx(0.40, abs=0.005)


def test_a_wall_ahead_and_its_reflector():
    params = LaserScannerParams(mode="fixed", fixed_pitch_deg=0.0)
    scan, scanner = _scan_once("models/worlds/lab.sdf", [4.0, 4.5, 0.0], params)
    assert isinstance(scan, LaserScan) and scan.words.size == 101
    ahead = np.argmin(np.abs(scan.angles - math.pi / 2))
    # The inner wall's face at x = 5.95 and its reflector post (r = 4 cm) at x = 6.15.
    laser_x = 4.0 + load_robot_geometry().p_BP[0] + load_robot_geometry().p_PL[0]
    assert scan.ranges[ahead] == pytest.approx(5.95 - laser_x, abs=2e-3)


def test_non_finite_pose_is_refused():
    with pytest.raises(ValueError, match="base_pose is not finite"):
        _scan_once("models/worlds/arch_corridor.sdf", [np.nan, 0.0, 0.0],
                   LaserScannerParams(mode="fixed"))


def test_beam_poses_interpolated_in_the_pose_samples():
    """Headings interpolate the short way across ±π; times outside the samples hold the ends."""
    from mssr_drake.numeric import interpolate_poses

    times = np.array([0.0, 0.005, 0.010])
    poses = np.array([[0.0, 0.0, 3.10], [0.01, 0.0, -3.13], [0.02, 0.0, -3.08]])
    out = interpolate_poses(np.array([-1.0, 0.0025, 0.0075, 1.0]), times, poses)
    np.testing.assert_allclose(out[:, 0], [0.0, 0.005, 0.015, 0.02])
    expected = [3.10, 3.10 + (2 * np.pi - 6.23) / 2, 3.10 + (2 * np.pi - 6.23) + 0.025,
                3.10 + (2 * np.pi - 6.23) + 0.05]
    np.testing.assert_allclose(np.remainder(out[:, 2] - np.array(expected) + np.pi, 2 * np.pi)
                               - np.pi, 0.0, atol=1e-12)


def test_one_pose_interpolated_at_a_float_time_is_the_one_in_an_array_of_times():
    """One implementation for both: a float time gives exactly what the same time gives in
    an array; between two samples the heading moves the short way from the earlier."""
    from mssr_drake.numeric import interpolate_poses

    rng = np.random.default_rng(5)
    times = np.cumsum(rng.uniform(0.01, 0.05, 12))
    poses = np.column_stack([rng.normal(size=12), rng.normal(size=12),
                             np.cumsum(rng.uniform(-1.5, 1.5, 12)) + 3.0])  # across ±π
    ts = np.concatenate([rng.uniform(times[0] - 0.1, times[-1] + 0.1, 200), times])
    batch = interpolate_poses(ts, times, poses)
    for t, expected in zip(ts, batch):
        got = interpolate_poses(float(t), times, poses)
        np.testing.assert_array_equal(got, expected)
        k = int(np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2))
        turn = math.remainder(poses[k + 1, 2] - poses[k, 2], 2 * math.pi)
        u = min(max((t - times[k]) / (times[k + 1] - times[k]), 0.0), 1.0)
        assert got[2] == pytest.approx(poses[k, 2] + u * turn, abs=1e-12)

