import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, InitializeAutoDiff

from mssr_drake.messages import ControllerStatus
from mssr_drake.numeric import sin_over_x, wrap_angle
from mssr_drake.scenario import LyapunovControllerParams, RobotParams
from mssr_drake.systems.navigation.lyapunov import LyapunovPoseController
from mssr_drake.systems.navigation.lyapunov_math import (
    lyapunov_command,
    navigation_variables,
    pose_control_step,
    saturate_uniformly,
    wheel_speed_command,
)

CONTROLLER = LyapunovControllerParams()
ROBOT = RobotParams()
angles = st.floats(-50, 50, allow_nan=False)


@given(angles)
def test_wrap_angle_range_and_equivalence(a):
    w = wrap_angle(a)
    assert -np.pi < w <= np.pi
    assert np.cos(w) == pytest.approx(np.cos(a), abs=1e-9)
    assert np.sin(w) == pytest.approx(np.sin(a), abs=1e-9)


def test_wrap_angle_pi_maps_to_pi():
    np.testing.assert_allclose(wrap_angle(np.array([np.pi, -np.pi, 3 * np.pi])), [np.pi] * 3)


@given(st.floats(-1e-3, 1e-3, allow_nan=False))
def test_sin_over_x_has_no_singularity(x):
    expected = 1 - x * x / 6 + x**4 / 120
    assert sin_over_x(x) == pytest.approx(expected, rel=1e-12)
    ad = sin_over_x(AutoDiffXd(x, np.array([1.0])))
    assert ad.value() == pytest.approx(expected, rel=1e-12)
    assert ad.derivatives()[0] == pytest.approx(-x / 3, abs=1e-9)  # d/dx(sin x / x) ≈ −x/3


def test_navigation_variables_eq17():
    rho, alpha, phi = navigation_variables([0, 0, 0], [2, 2, np.radians(90)])
    assert rho == pytest.approx(np.hypot(2, 2))
    assert alpha == pytest.approx(np.pi / 4)
    assert phi == pytest.approx(np.pi / 4 - np.pi / 2)


def test_law_is_eq20_without_the_printed_rho():
    rho, alpha, phi, k_v, k_alpha, h = 2.0, 0.4, -0.7, 0.5, 2.0, 4.0
    v, omega = lyapunov_command(rho, alpha, phi, k_v=k_v, k_alpha=k_alpha, h=h)
    assert v == pytest.approx(k_v * rho * np.cos(alpha))
    cross = k_v * np.cos(alpha) * np.sin(alpha) / alpha * (alpha + h * phi)
    assert omega == pytest.approx(k_alpha * alpha + cross)
    _, omega_printed = lyapunov_command(rho, alpha, phi, k_v=k_v, k_alpha=k_alpha, h=h,
                                        law="as_printed")
    assert omega_printed == pytest.approx(k_alpha * alpha + cross / rho)


@given(st.floats(-20, 20), st.floats(-20, 20))
def test_uniform_saturation_keeps_the_curvature_and_the_limits(v, omega):
    v_s, omega_s, s = saturate_uniformly(v, omega, max_linear_speed=0.5, max_angular_speed=1.5)
    assert 0 < s <= 1
    assert abs(v_s) <= 0.5 + 1e-12 and abs(omega_s) <= 1.5 + 1e-12
    assert v_s * omega == pytest.approx(omega_s * v, abs=1e-9)  # same curvature
    if abs(v) <= 0.5 and abs(omega) <= 1.5:
        assert (v_s, omega_s) == (v, omega)


@given(st.floats(-0.5, 0.5), st.floats(-1.5, 1.5))
def test_wheel_speed_limit_scales_both_wheels(v, omega):
    robot = RobotParams(max_wheel_speed=5.0)
    w_R, w_L, v_s, omega_s = wheel_speed_command(v, omega, robot)
    assert max(abs(w_R), abs(w_L)) <= 5.0 + 1e-9
    assert v_s * omega == pytest.approx(omega_s * v, abs=1e-9)
    np.testing.assert_allclose([robot.wheel_radius * (w_R + w_L) / 2,
                                robot.wheel_radius * (w_R - w_L) / robot.wheel_base],
                               [v_s, omega_s], atol=1e-12)


@pytest.mark.parametrize("pose, goal", [
    ([np.nan, 0, 0], [2, 2, 0]), ([0, np.inf, 0], [2, 2, 0]), ([0, 0, 0], [2, np.nan, 0])])
def test_non_finite_input_gives_zero_command_and_a_flag(pose, goal):
    step = pose_control_step(pose, goal, 0.0, CONTROLLER, ROBOT)
    for key in ("v", "omega", "omega_R", "omega_L"):
        assert step[key] == 0.0
    assert step["invalid_input"] == 1.0 and step["at_goal"] == 0.0


def test_printed_law_at_the_goal_position_gives_no_nan_command():
    printed = LyapunovControllerParams(law="as_printed")
    step = pose_control_step([2, 2, 0.0], [2, 2, 1.0], 0.0, printed, ROBOT)
    assert all(np.isfinite(step[k]) for k in ("v", "omega", "omega_R", "omega_L"))
    assert step["invalid_input"] == 1.0


def test_goal_tolerance_with_hysteresis():
    goal = [2.0, 2.0, 0.0]
    inside = [2.004, 2.0, np.radians(0.4)]
    between = [2.008, 2.0, 0.0]   # outside the tolerance, inside twice it
    assert pose_control_step(inside, goal, 0.0, CONTROLLER, ROBOT)["at_goal"] == 1.0
    assert pose_control_step(inside, goal, 0.0, CONTROLLER, ROBOT)["v"] == 0.0
    assert pose_control_step(between, goal, 0.0, CONTROLLER, ROBOT)["at_goal"] == 0.0
    assert pose_control_step(between, goal, 1.0, CONTROLLER, ROBOT)["at_goal"] == 1.0
    assert pose_control_step([2.02, 2.0, 0.0], goal, 1.0, CONTROLLER, ROBOT)["at_goal"] == 0.0


def test_vectorised_step_equals_scalar_steps():
    rng = np.random.default_rng(3)
    poses = rng.uniform(-3, 3, (50, 3))
    goals = rng.uniform(-3, 3, (50, 3))
    batch = pose_control_step(poses, goals, np.zeros(50), CONTROLLER, ROBOT)
    for i in range(50):
        one = pose_control_step(poses[i], goals[i], 0.0, CONTROLLER, ROBOT)
        for key in batch:
            assert batch[key][i] == pytest.approx(float(one[key]), abs=1e-15)


def _controller_update(system, context):
    state = system.EvalUniquePeriodicDiscreteUpdate(context)
    return [state.get_vector(i).CopyToVector() for i in range(3)]


def test_system_holds_the_command_of_the_law():
    system = LyapunovPoseController(controller=CONTROLLER, robot=ROBOT)
    context = system.CreateDefaultContext()
    system.get_pose_input_port().FixValue(context, [0.1, -0.2, 0.3])
    system.get_goal_pose_input_port().FixValue(context, [2.0, 2.0, 1.0])
    wheels, twist, status = _controller_update(system, context)
    step = pose_control_step([0.1, -0.2, 0.3], [2.0, 2.0, 1.0], 0.0, CONTROLLER, ROBOT)
    np.testing.assert_allclose(wheels, [step["omega_R"], step["omega_L"]])
    np.testing.assert_allclose(twist, [step["v"], step["omega"]])
    status = ControllerStatus(*status)
    assert status.at_goal == 0 and status.invalid_input == 0
    assert np.isnan(status.time_goal_reached)


def test_system_with_nan_pose_outputs_zero_and_flag():
    system = LyapunovPoseController()
    context = system.CreateDefaultContext()
    system.get_pose_input_port().FixValue(context, [np.nan, 0, 0])
    system.get_goal_pose_input_port().FixValue(context, [2.0, 2.0, 1.0])
    wheels, twist, status = _controller_update(system, context)
    np.testing.assert_array_equal(np.concatenate([wheels, twist]), 0.0)
    status = ControllerStatus(*status)
    assert status.at_goal == 0 and status.invalid_input == 1


def test_autodiff_jacobian_of_the_controller_matches_finite_differences():
    system = LyapunovPoseController(controller=CONTROLLER, robot=ROBOT).ToAutoDiffXd()
    context = system.CreateDefaultContext()
    pose = np.array([1.5, 1.2, 0.6])  # near the goal: the limits are inactive
    goal = np.array([2.0, 2.0, 1.0])
    system.get_input_port(0).FixValue(context, InitializeAutoDiff(pose))
    system.get_input_port(1).FixValue(context, np.array([AutoDiffXd(g) for g in goal]))
    state = system.EvalUniquePeriodicDiscreteUpdate(context)
    jacobian = ExtractGradient(state.get_vector(0).CopyToVector())

    def wheels(p):
        s = pose_control_step(p, goal, 0.0, CONTROLLER, ROBOT)
        return np.array([s["omega_R"], s["omega_L"]])

    eps = 1e-7
    numeric = np.column_stack([(wheels(pose + eps * e) - wheels(pose - eps * e)) / (2 * eps)
                               for e in np.eye(3)])
    np.testing.assert_allclose(jacobian, numeric, rtol=1e-6, atol=1e-6)


def test_final_alignment_turns_in_place_inside_the_position_tolerance():
    c = LyapunovControllerParams(final_alignment=True)
    goal = [2.0, 2.0, 0.0]
    step = pose_control_step([2.003, 2.0, 0.3], goal, 0.0, c, ROBOT)
    assert step["aligning"] == 1.0 and step["v"] == pytest.approx(0.0, abs=1e-12)
    assert step["omega"] == pytest.approx(-c.k_alpha * 0.3)
    # having started, it keeps aligning within twice the tolerance
    assert pose_control_step([2.008, 2.0, 0.3], goal, 0.0, c, ROBOT, 1.0)["aligning"] == 1.0
    assert pose_control_step([2.008, 2.0, 0.3], goal, 0.0, c, ROBOT, 0.0)["aligning"] == 0.0
    assert pose_control_step([2.008, 2.0, 0.3], goal, 0.0, CONTROLLER, ROBOT,
                             1.0)["aligning"] == 0.0


def test_an_aligned_robot_a_little_out_of_the_position_tolerance_is_at_the_goal():
    """Turning in place began inside the position tolerance; the estimate wandered out to 1.5
    times it (a real turn moves the laser and the wheels' contact): aligned, it is at the goal,
    not held turning in place for ever. Never aligning, 1.5 times is not at the goal."""
    c = LyapunovControllerParams(final_alignment=True)
    goal = [2.0, 2.0, 0.3]
    out = [2.0 + 1.5 * c.position_tolerance, 2.0, 0.3]
    assert pose_control_step(out, goal, 0.0, c, ROBOT, 1.0)["at_goal"] == 1.0
    assert pose_control_step(out, goal, 0.0, c, ROBOT, 0.0)["at_goal"] == 0.0


coordinate = st.one_of(st.floats(-5, 5), st.sampled_from([0.0, np.nan, np.inf, -np.inf]))


@given(st.lists(coordinate, min_size=3, max_size=3), st.lists(coordinate, min_size=3, max_size=3),
       st.sampled_from([0.0, 1.0]), st.sampled_from([0.0, 1.0]), st.booleans(),
       st.sampled_from([1e-3, 0.05, 0.5]), st.sampled_from(["corrected", "as_printed"]))
def test_one_law_on_floats_arrays_and_autodiff(pose, goal, at_goal, aligning, align, tol, law):
    """pose_control_step is written once: on Python floats (the LeafSystem's hot path), on
    arrays (the batch analyses) and on AutoDiffXd (Linearize) it gives the same command,
    flag for flag."""
    import dataclasses as dc

    from mssr_drake.numeric import ARRAY, AUTODIFF, FLOAT

    controller = dc.replace(LyapunovControllerParams(), final_alignment=align,
                            position_tolerance=tol, law=law)
    a = pose_control_step(np.array(pose), np.array(goal), at_goal, controller, ROBOT, aligning,
                          xp=ARRAY)
    b = pose_control_step(pose, goal, at_goal, controller, ROBOT, aligning, xp=FLOAT)
    c = pose_control_step([AutoDiffXd(v, np.ones(1)) for v in pose], goal, at_goal, controller,
                          ROBOT, aligning, xp=AUTODIFF)
    for key in a:
        np.testing.assert_allclose(float(a[key]), b[key], rtol=1e-12, atol=1e-12, err_msg=key)
        value = c[key].value() if isinstance(c[key], AutoDiffXd) else c[key]
        np.testing.assert_allclose(value, b[key], rtol=1e-12, atol=1e-12, err_msg=key)
