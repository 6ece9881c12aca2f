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
