"""The numeric namespaces: a law written once gives the same numbers on Python floats, on
arrays and on AutoDiffXd (and its derivatives through AutoDiffXd are right)."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from pydrake.autodiffutils import AutoDiffXd

from mssr_drake.kinematics import differential_drive_derivatives
from mssr_drake.numeric import (
    ARRAY,
    AUTODIFF,
    FLOAT,
    SYMBOLIC,
    namespace,
    sin_over_x,
    uniform_scale,
    wrap_angle,
)
from mssr_drake.scenario import RobotParams

values = st.one_of(st.floats(-60, 60), st.sampled_from([0.0, math.pi, -math.pi, 1e-5,
                                                        math.nan, math.inf]))


def _ad(x):
    return AutoDiffXd(x, np.ones(1))


def _same(a, b):
    return (math.isnan(a) and math.isnan(b)) or a == pytest.approx(b, rel=1e-13, abs=1e-15)


@pytest.mark.filterwarnings("ignore:invalid value")        # numpy's, for inf and NaN
@given(values)
def test_wrap_angle_is_one_law_on_every_namespace(a):
    f, v = wrap_angle(a, FLOAT), float(wrap_angle(np.array([a]), ARRAY)[0])
    d = wrap_angle(_ad(a), AUTODIFF)
    assert _same(f, v) and _same(f, d.value())
    if math.isfinite(a):
        assert -math.pi <= f <= math.pi and math.cos(f) == pytest.approx(math.cos(a), abs=1e-9)
        assert d.derivatives()[0] == 1.0                     # whole turns are constants


@pytest.mark.filterwarnings("ignore:invalid value")
@given(values)
def test_sin_over_x_is_one_law_on_every_namespace(x):
    f, v = sin_over_x(x, FLOAT), float(sin_over_x(np.array([x]), ARRAY)[0])
    d = sin_over_x(_ad(x), AUTODIFF)
    assert _same(f, v) and _same(f, d.value())
    if math.isfinite(x) and abs(x) > 1e-3:
        exact = (math.cos(x) * x - math.sin(x)) / (x * x)    # d/dx sin(x)/x
        assert d.derivatives()[0] == pytest.approx(exact, rel=1e-9, abs=1e-12)


@given(st.lists(st.floats(0, 50), min_size=1, max_size=4))
def test_uniform_scale_brings_every_ratio_within_one(ratios):
    for xp, make in ((FLOAT, float), (AUTODIFF, _ad)):
        s = uniform_scale(*map(make, ratios), xp=xp)
        s = s.value() if isinstance(s, AutoDiffXd) else s
        assert 0 < s <= 1 and all(s * r <= 1 + 1e-12 for r in ratios)
        assert s == pytest.approx(float(uniform_scale(*map(np.array, ratios), xp=ARRAY)))


@given(st.floats(-4, 4), st.floats(-20, 20), st.floats(-20, 20))
def test_the_plant_equations_are_one_law_on_every_namespace(theta, w_R, w_L):
    robot = RobotParams()
    a, _ = differential_drive_derivatives(np.array([0.1, -0.2, theta]), w_R, w_L, robot)
    b, _ = differential_drive_derivatives([0.1, -0.2, theta], w_R, w_L, robot, xp=FLOAT)
    c, _ = differential_drive_derivatives([_ad(0.1), _ad(-0.2), _ad(theta)], w_R, w_L, robot)
    np.testing.assert_allclose(a, b, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose([getattr(e, "value", lambda: e)() for e in c], b, rtol=1e-14,
                               atol=1e-14)


def test_the_namespace_is_the_widest_the_values_need():
    from pydrake.symbolic import Variable

    assert namespace(1.0, 2) is FLOAT and namespace(np.float64(1.0)) is FLOAT
    assert namespace(np.zeros(3), 1.0) is ARRAY
    assert namespace(_ad(1.0), np.zeros(3)) is AUTODIFF
    assert namespace([_ad(1.0), 0.0, 0.0]) is AUTODIFF
    assert namespace(np.array([Variable("x")]), _ad(1.0)) is SYMBOLIC
    with pytest.raises(TypeError):
        namespace("a string")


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
