"""The simulated station: the half of the diagram that is the robot, in simulation
(docs/architecture.md).

``MakeSimulatedStation(scenario)`` builds the simulated robot: the plant, the
sensors and the scanner reading one SDF world. Its twin is
:func:`mssr_drake.hw.station.MakeHardwareStation`, the robot's serial devices
behind the same port names; :func:`mssr_drake.diagram.MakeStation` picks one, so
that the navigation diagram runs on either unchanged — the pattern of Drake's
``examples/hardware_sim`` and of ``manipulation/station.py``.

Exported ports (both variants):

- ``base.wheel_speed_command`` (in): (ω_R, ω_L) [rad/s].
- ``base.wheel_speed_measured`` (out): the wheel speeds the base turns at.
- ``base.pose_measured`` (out): the pose measurement a navigation without the EKF
  is fed: in simulation the true pose with the bounded noise of eq. 21–22
  (``scenario.pose_sensor``), on the robot the base's odometry.

With a world (``scenario.world``), the sensors too:

- ``scanner.scan`` (out): the LMS-211's latest frame (a :class:`~mssr_drake.messages.LaserScan`).
- ``scanner.pitch`` (out): the tilt mount's pitch [rad].
- ``encoders.wheel_speed`` (out): the wheel speeds the encoders measured.
- ``compass.heading`` (out): the compass's latest reading (a ``Measurement``).
- ``camera.bearings`` (out): the camera's latest bearings (a ``Measurement``).
- ``sonar.ranges``, ``sonar.times`` (out): each ultrasonic ranger's last range
  [m] (NaN: no echo) and when it was measured, in the order of the robot's
  sonar_* frames.

Simulation only (as manipulation's station exports its ``query_object``):

- ``ground_truth.pose`` (out): the plant's true pose, for logs and metrics.
- ``people.state`` (out, with ``scenario.people``): each walking person's (x, y, vx, vy).
"""

import numpy as np
from pydrake.common import RandomDistribution
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import RandomSource

from mssr_drake.kinematics import WheelGeometry
from mssr_drake.scenario import Scenario
from mssr_drake.systems.station.people import Walkers, check_people, floor_plan
from mssr_drake.systems.station.plant import CompiledDifferentialDrivePlant
from mssr_drake.systems.station.scanner import TiltingLaserScanner
from mssr_drake.systems.station.sensors import (
    BlobCamera,
    BoundedNoisePoseSensor,
    Compass,
    WheelEncoders,
)
from mssr_drake.systems.station.sonar import SonarRing
from mssr_drake.world import load_robot_geometry, load_world, resolve_world_path

BASE = "base"
SCANNER = "scanner"


def scanner_systematic_bias(scenario: Scenario) -> float:
    """The LMS's systematic range error for this run: uniform in ±range_bias_bound,
    drawn once from the scenario's seed (one scanner, one calibration error)."""
    bound = scenario.scanner.range_bias_bound
    rng = np.random.default_rng([scenario.random_seed, 0x4C4D53])  # "LMS"
    return float(rng.uniform(-bound, bound)) if bound > 0 else 0.0


def MakeSimulatedStation(scenario: Scenario) -> Diagram:
    """Builds the simulated station Diagram for ``scenario``; see the module docstring for
    its ports."""
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem(BASE, CompiledDifferentialDrivePlant(
        robot=scenario.robot, wheels=actual_wheels(scenario)))
    builder.ExportInput(plant.get_wheel_speed_command_input_port(), "base.wheel_speed_command")
    builder.ExportOutput(plant.get_wheel_speed_output_port(), "base.wheel_speed_measured")

    sensor = scenario.pose_sensor
    if sensor.noise_bound_position > 0 or sensor.noise_bound_heading > 0:
        noise = builder.AddNamedSystem("pose_noise", RandomSource(
            RandomDistribution.kUniform, 3, sampling_interval_sec=sensor.sample_period))
        pose_sensor = builder.AddNamedSystem("pose_sensor", BoundedNoisePoseSensor(params=sensor))
        builder.Connect(plant.get_pose_output_port(), pose_sensor.GetInputPort("pose"))
        builder.Connect(noise.get_output_port(), pose_sensor.GetInputPort("uniform_noise"))
        builder.ExportOutput(pose_sensor.GetOutputPort("pose_measured"), "base.pose_measured")
    else:
        builder.ExportOutput(plant.get_pose_output_port(), "base.pose_measured")
    if scenario.world is not None:
        world = load_world(resolve_world_path(scenario.world))
        walkers = _add_people(builder, scenario, plant, world)
        people = None if walkers is None else (scenario.people, walkers.num_people())
        scanner = builder.AddNamedSystem(SCANNER, TiltingLaserScanner(
            world=world, geometry=load_robot_geometry(), params=scenario.scanner,
            systematic_bias=scanner_systematic_bias(scenario), people=people))
        builder.Connect(plant.get_pose_output_port(), scanner.get_base_pose_input_port())
        if scenario.scanner.range_noise_std > 0:
            noise = builder.AddNamedSystem("scanner_noise", RandomSource(
                RandomDistribution.kGaussian, scanner.num_beams(),
                sampling_interval_sec=scanner.period))
            builder.Connect(noise.get_output_port(), scanner.get_range_noise_input_port())
        builder.ExportOutput(scanner.GetOutputPort("scan"), "scanner.scan")
        builder.ExportOutput(scanner.GetOutputPort("pitch"), "scanner.pitch")
        _add_ekf_sensors(builder, scenario, plant, world, people)
        _add_sonar(builder, scenario, plant, world, people)
        if walkers is not None:
            for name in (SCANNER, "sonar", "camera"):
                builder.Connect(walkers.GetOutputPort("people"),
                                builder.GetSubsystemByName(name).GetInputPort("people"))
            builder.ExportOutput(walkers.GetOutputPort("people"), "people.state")
    builder.ExportOutput(plant.get_pose_output_port(), "ground_truth.pose")
    diagram = builder.Build()
    diagram.set_name("station")
    return diagram


def _add_people(builder, scenario: Scenario, plant, world) -> Walkers | None:
    """The people walking in the world (``scenario.people``), or None if there are none."""
    params = scenario.people
    if not (params.count or params.routes):
        return None
    geometry = load_robot_geometry()
    plan = floor_plan(world, params)
    start = scenario.initial_pose.to_vector()
    check_people(plan, params, start, geometry.footprint_radius)
    walkers = builder.AddNamedSystem("people", Walkers(
        plan=plan, params=params, robot_radius=geometry.footprint_radius, start_xy=start[:2],
        seed=scenario.random_seed))
    builder.Connect(plant.get_pose_output_port(), walkers.GetInputPort("robot_pose"))
    return walkers


def _add_sonar(builder, scenario: Scenario, plant, world, people=None) -> None:
    params = scenario.sensors.sonar
    sonar = builder.AddNamedSystem("sonar", SonarRing(
        world=world, sonars=load_robot_geometry().sonars, params=params, people=people))
    builder.Connect(plant.get_pose_output_port(), sonar.GetInputPort("base_pose"))
    uniform = builder.AddNamedSystem("sonar_echo", RandomSource(
        RandomDistribution.kUniform, sonar.GetInputPort("uniform").size(),
        sampling_interval_sec=params.ranging_period))
    builder.Connect(uniform.get_output_port(), sonar.GetInputPort("uniform"))
    if params.noise_std > 0:
        noise = builder.AddNamedSystem("sonar_noise", RandomSource(
            RandomDistribution.kGaussian, 1, sampling_interval_sec=params.ranging_period))
        builder.Connect(noise.get_output_port(), sonar.GetInputPort("noise"))
    builder.ExportOutput(sonar.GetOutputPort("ranges"), "sonar.ranges")
    builder.ExportOutput(sonar.GetOutputPort("times"), "sonar.times")


def actual_wheels(scenario: Scenario) -> WheelGeometry | None:
    """The wheels the simulated robot really has (UMBmark errors), None if nominal."""
    e = scenario.sensors.encoders
    if e.right_wheel_radius_error == e.left_wheel_radius_error == e.wheel_base_error == 0:
        return None
    r = scenario.robot
    return WheelGeometry(right_radius=r.wheel_radius * (1 + e.right_wheel_radius_error),
                         left_radius=r.wheel_radius * (1 + e.left_wheel_radius_error),
                         wheel_base=r.wheel_base * (1 + e.wheel_base_error))


def _gaussian(builder, name, size, period):
    return builder.AddNamedSystem(name, RandomSource(RandomDistribution.kGaussian, size,
                                                     sampling_interval_sec=period))


def _add_ekf_sensors(builder, scenario: Scenario, plant, world, people=None) -> None:
    p = scenario.sensors
    encoders = builder.AddNamedSystem("encoders", WheelEncoders(params=p.encoders))
    builder.Connect(plant.get_wheel_speed_output_port(), encoders.GetInputPort("wheel_speed"))
    builder.Connect(_gaussian(builder, "encoder_noise", 2, encoders.period).get_output_port(),
                    encoders.GetInputPort("noise"))
    builder.ExportOutput(encoders.GetOutputPort("wheel_speed_measured"), "encoders.wheel_speed")

    compass = builder.AddNamedSystem("compass", Compass(params=p.compass,
                                                        zones=world.magnetic_zones))
    builder.Connect(plant.get_pose_output_port(), compass.GetInputPort("pose"))
    builder.Connect(_gaussian(builder, "compass_noise", 1, compass.period).get_output_port(),
                    compass.GetInputPort("noise"))
    builder.ExportOutput(compass.GetOutputPort("heading"), "compass.heading")

    camera = builder.AddNamedSystem("camera", BlobCamera(
        params=p.camera, world=world, camera_offset=load_robot_geometry().camera_offset,
        people=people))
    n = max(1, len(world.landmarks))
    builder.Connect(plant.get_pose_output_port(), camera.GetInputPort("pose"))
    builder.Connect(_gaussian(builder, "camera_noise", n, camera.period).get_output_port(),
                    camera.GetInputPort("noise"))
    detection = builder.AddNamedSystem("camera_detection", RandomSource(
        RandomDistribution.kUniform, n, sampling_interval_sec=camera.period))
    builder.Connect(detection.get_output_port(), camera.GetInputPort("detection"))
    builder.ExportOutput(camera.GetOutputPort("bearings"), "camera.bearings")


def station_plant(station: Diagram) -> CompiledDifferentialDrivePlant:
    """The simulated station's plant (DifferentialDrivePlant's equations, in C++)."""
    return station.GetSubsystemByName(BASE)

