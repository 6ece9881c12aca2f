"""The wheel odometry system (the hardware station's base.pose_measured), alone."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from mssr_drake.scenario import RobotParams
from mssr_drake.systems.station.odometry import WheelOdometry


def _odometry_after(speeds, seconds, initial_pose=(1.0, 2.0, 0.0)):
    robot = RobotParams()
    builder = DiagramBuilder()
    odometry = builder.AddSystem(WheelOdometry(robot=robot, period=0.02,
                                               initial_pose=initial_pose))
    source = builder.AddSystem(ConstantVectorSource(list(speeds)))
    builder.Connect(source.get_output_port(), odometry.GetInputPort("wheel_speed"))
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(seconds)
    context = odometry.GetMyContextFromRoot(simulator.get_context())
    return odometry.GetOutputPort("pose").Eval(context), robot


def test_equal_wheel_speeds_drive_straight_and_opposite_ones_turn_in_place():
    pose, robot = _odometry_after((2.0, 2.0), 1.0)
    # 50 periods of 20 ms (the first at t = 0): 1 s at 2 rad/s on wheels of radius r
    np.testing.assert_allclose(pose, [1.0 + 2.0 * robot.wheel_radius * 1.0, 2.0, 0.0],
                               atol=1e-9)
    pose, robot = _odometry_after((1.0, -1.0), 1.0)
    turned = 2 * 1.0 * robot.wheel_radius / robot.wheel_base * 1.0     # ω = r (ω_R − ω_L) / b
    np.testing.assert_allclose(pose, [1.0, 2.0, turned], atol=1e-9)
    pose, _ = _odometry_after((20.0, -20.0), 1.0)
    assert -math.pi < pose[2] <= math.pi                                 # wrapped


def test_a_sample_that_is_not_finite_leaves_the_pose():
    pose, _ = _odometry_after((math.nan, 1.0), 0.5, initial_pose=(0.5, -0.5, 0.3))
    assert pose.tolist() == pytest.approx([0.5, -0.5, 0.3])
