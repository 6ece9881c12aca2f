import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from pydrake.systems.analysis import Simulator
from pydrake.systems.primitives import Linearize

from mssr_drake.kinematics import clip_wheel_speeds, twist_to_wheel_speeds, wheel_speeds_to_twist
from mssr_drake.scenario import RobotParams
from mssr_drake.systems.station.plant import DifferentialDrivePlant

ROBOT = RobotParams()
speeds = st.floats(-50, 50, allow_nan=False)


@given(speeds, speeds)
def test_twist_and_wheel_speeds_are_inverse(w_R, w_L):
    v, omega = wheel_speeds_to_twist(w_R, w_L, wheel_radius=0.08, wheel_base=0.4)
    back = twist_to_wheel_speeds(v, omega, wheel_radius=0.08, wheel_base=0.4)
    np.testing.assert_allclose(back, (w_R, w_L), atol=1e-9)


def test_eq2_kinematics():
    # v = R(ω_R + ω_L)/2, ω = R(ω_R − ω_L)/L
    v, omega = wheel_speeds_to_twist(5.0, 3.0, wheel_radius=0.1, wheel_base=0.5)
    assert v == pytest.approx(0.4) and omega == pytest.approx(0.4)


def _plant_context(command, pose=(0.0, 0.0, 0.0), robot=ROBOT):
    plant = DifferentialDrivePlant(robot=robot)
    context = plant.CreateDefaultContext()
    plant.set_pose(context, pose)
    plant.get_wheel_speed_command_input_port().FixValue(context, command)
    return plant, context


def test_derivatives_follow_eq18():
    plant, context = _plant_context([6.0, 4.0], pose=(1.0, 2.0, 0.3))
    v, omega = 0.08 * 10 / 2, 0.08 * 2 / 0.4
    np.testing.assert_allclose(plant.EvalTimeDerivatives(context).CopyToVector(),
                               [v * np.cos(0.3), v * np.sin(0.3), omega], rtol=1e-14)


def test_wheel_speed_output_is_after_the_motor_limits():
    plant, context = _plant_context([25.0, -3.0])
    np.testing.assert_allclose(plant.get_wheel_speed_output_port().Eval(context), [10.0, -3.0])
    pose_dot = plant.EvalTimeDerivatives(context).CopyToVector()
    assert pose_dot[0] == pytest.approx(0.08 * 7 / 2)


def test_a_circle_closes():
    # Constant wheel speeds: a circle of radius v/ω, closing after 2π/ω.
    plant, context = _plant_context([6.0, 4.0])
    omega = 0.08 * 2 / 0.4
    simulator = Simulator(plant, context)
    simulator.get_mutable_integrator().set_target_accuracy(1e-10)
    simulator.AdvanceTo(2 * np.pi / omega)
    pose = plant.get_pose_output_port().Eval(context)
    np.testing.assert_allclose(pose[:2], [0, 0], atol=1e-6)
    assert pose[2] == pytest.approx(2 * np.pi)


def test_non_finite_command_is_refused():
    plant, context = _plant_context([np.nan, 0.0])
    with pytest.raises(ValueError, match="wheel_speed_command is not finite"):
        plant.EvalTimeDerivatives(context)


def test_template_system_converts_and_linearizes():
    plant, context = _plant_context([5.0, 5.0], pose=(0, 0, 0.5))
    assert plant.ToAutoDiffXd() is not None and plant.ToSymbolic() is not None
    linear = Linearize(plant, context, equilibrium_check_tolerance=1e3)
    v = 0.08 * 5.0
    np.testing.assert_allclose(linear.A(), [[0, 0, -v * np.sin(0.5)], [0, 0, v * np.cos(0.5)],
                                            [0, 0, 0]], atol=1e-12)
    R, L = 0.08, 0.4
    np.testing.assert_allclose(linear.B(), [[R / 2 * np.cos(0.5)] * 2, [R / 2 * np.sin(0.5)] * 2,
                                            [R / L, -R / L]], atol=1e-12)


@given(speeds, speeds)
def test_clip_is_per_wheel(w_R, w_L):
    c_R, c_L = clip_wheel_speeds(np.array(w_R), np.array(w_L), max_wheel_speed=10.0)
    assert abs(c_R) <= 10 and abs(c_L) <= 10
    assert c_R == (w_R if abs(w_R) <= 10 else np.sign(w_R) * 10)


def test_the_compiled_plant_integrates_as_the_python_one():
    """The station's C++ plant (CompiledDifferentialDrivePlant) against DifferentialDrivePlant:
    the same trajectory under a saturating, turning command, the same wheel speeds."""
    import warnings

    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from mssr_drake.kinematics import WheelGeometry
    from mssr_drake.systems.station.plant import (
        CompiledDifferentialDrivePlant,
        DifferentialDrivePlant,
    )

    robot = RobotParams()
    wheels = WheelGeometry(robot.wheel_radius * 1.01, robot.wheel_radius * 0.99,
                           robot.wheel_base * 1.02)
    out = []
    for make in (DifferentialDrivePlant, CompiledDifferentialDrivePlant):
        with warnings.catch_warnings():
            warnings.simplefilter("error")          # building it warns of nothing
            plant = make(robot=robot, wheels=wheels)
        builder = DiagramBuilder()
        builder.AddSystem(plant)
        command = builder.AddSystem(ConstantVectorSource([2.0 * robot.max_wheel_speed, 3.0]))
        builder.Connect(command.get_output_port(), plant.get_wheel_speed_command_input_port())
        diagram = builder.Build()
        simulator = Simulator(diagram)
        context = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
        plant.set_pose(context, [0.5, -1.0, 0.3])
        simulator.AdvanceTo(4.0)
        out.append((plant.get_pose_output_port().Eval(context).copy(),
                    plant.get_wheel_speed_output_port().Eval(context).copy()))
    np.testing.assert_allclose(out[1][0], out[0][0], rtol=1e-9, atol=1e-9)
    np.testing.assert_array_equal(out[1][1], out[0][1])
    assert out[1][1][0] == robot.max_wheel_speed          # saturated
