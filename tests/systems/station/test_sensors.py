"""The simulated sensors: the wheel encoders, the compass and its magnetic zones."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from mssr_drake.scenario import CompassParams, EncoderParams
from mssr_drake.systems.station.sensors import Compass, WheelEncoders
from mssr_drake.systems.station.sensors_math import encoder_ticks, magnetic_deflection


def test_encoder_quantisation_and_speed():
    p = EncoderParams(rate_hz=50.0, ticks_per_revolution=2048, wheel_speed_noise_delta=0.0)
    encoders = WheelEncoders(params=p)
    context = encoders.CreateDefaultContext()
    encoders.GetInputPort("wheel_speed").FixValue(context, [10.0, -5.0])
    Simulator(encoders, context).AdvanceTo(1.0)
    measured = encoders.GetOutputPort("wheel_speed_measured").Eval(context)
    tick = 2 * math.pi / 2048
    # One period's whole ticks: within one tick per period of the truth.
    np.testing.assert_allclose(measured, [10.0, -5.0], atol=tick * 50 + 1e-12)
    assert encoder_ticks(2 * math.pi, 2048) == 2048


def test_encoders_count_the_period_just_ended_whatever_the_event_order():
    # A command that changes every 20 ms, as the controller's (period 0.02, offset 0);
    # the encoders count at 0.02 + (k − 1)·0.02, which for about a quarter of the k
    # is not the same double as k·0.02. Each count must be the period just ended.
    from pydrake.systems.framework import DiagramBuilder, LeafSystem

    class Command(LeafSystem):
        def __init__(self):
            LeafSystem.__init__(self)
            state = self.DeclareDiscreteState(2)
            self.DeclareStateOutputPort("command", state)
            self.DeclarePeriodicDiscreteUpdateEvent(0.02, 0.0, self._step)

        def _step(self, context, discrete_state):
            k = round(context.get_time() / 0.02)
            discrete_state.get_mutable_vector(0).SetFromVector([2.0 + 0.01 * k, -1.0 - 0.02 * k])

    builder = DiagramBuilder()
    command = builder.AddSystem(Command())
    encoders = builder.AddSystem(WheelEncoders(params=EncoderParams(
        rate_hz=50.0, ticks_per_revolution=10_000_000, wheel_speed_noise_delta=0.0)))
    builder.Connect(command.get_output_port(), encoders.GetInputPort("wheel_speed"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = encoders.GetMyContextFromRoot(simulator.get_mutable_context())
    tick = 2 * math.pi / 10_000_000
    for k in range(1, 400):          # 8 s: over a hundred of the differing instants
        simulator.AdvanceTo(k * 0.02 + 0.01)
        measured = encoders.GetOutputPort("wheel_speed_measured").Eval(context)
        # over ((k − 1)·0.02, k·0.02] the command set at (k − 1)·0.02 held
        np.testing.assert_allclose(measured, [2.0 + 0.01 * (k - 1), -1.0 - 0.02 * (k - 1)],
                                   atol=2 * tick / 0.02)


def test_magnetic_zone_deflects_the_compass():
    zones = [{"p_W": np.array([1.0, 0.0, 0.0]), "radius": 2.0, "deflection_deg": 20.0}]
    assert magnetic_deflection([1.0, 0.0], zones) == pytest.approx(math.radians(20))
    assert magnetic_deflection([2.0, 0.0], zones) == pytest.approx(math.radians(10))
    assert magnetic_deflection([5.0, 0.0], zones) == 0.0
    compass = Compass(params=CompassParams(bias_deg=2.0), zones=zones)
    context = compass.CreateDefaultContext()
    compass.GetInputPort("pose").FixValue(context, [2.0, 0.0, 0.5])
    Simulator(compass, context).AdvanceTo(0.25)
    reading = compass.GetOutputPort("heading").Eval(context)
    assert reading.seq == 2
    assert reading.values[0, 0] == pytest.approx(0.5 + math.radians(12))


# --- each sensor system alone, its inputs from sources


def test_the_pose_sensor_adds_the_bounded_error_of_its_uniform_samples():
    """u = 1 is the bound itself, u = 0 minus it, u = ½ no error (eq. 21)."""
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from mssr_drake.scenario import PoseSensorParams
    from mssr_drake.systems.station.sensors import BoundedNoisePoseSensor

    builder = DiagramBuilder()
    sensor = builder.AddSystem(BoundedNoisePoseSensor(params=PoseSensorParams(
        noise_bound_position=0.1, noise_bound_heading=0.05)))
    pose = builder.AddSystem(ConstantVectorSource([1.0, 2.0, 0.5]))
    uniform = builder.AddSystem(ConstantVectorSource([1.0, 0.0, 0.5]))
    builder.Connect(pose.get_output_port(), sensor.GetInputPort("pose"))
    builder.Connect(uniform.get_output_port(), sensor.GetInputPort("uniform_noise"))
    diagram = builder.Build()
    context = sensor.GetMyContextFromRoot(diagram.CreateDefaultContext())
    np.testing.assert_allclose(sensor.GetOutputPort("pose_measured").Eval(context),
                               [1.1, 1.9, 0.5], atol=1e-12)


def test_the_camera_gives_the_bearing_of_each_landmark_it_sees(shipped_world, robot_geometry):
    """In the lab, turned to face west from (1, 3): landmark 0 in view, 10° to the right, its
    bearing read back from the pixel it falls on; a detection draw above the probability
    and it is not seen."""
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from mssr_drake.scenario import CameraParams
    from mssr_drake.systems.station.sensors import BlobCamera
    from mssr_drake.systems.station.sensors_math import landmarks_in_view

    world, params, pose = shipped_world("lab"), CameraParams(), [1.0, 3.0, math.pi]
    ((index, phi),) = landmarks_in_view(world, np.array(pose), robot_geometry.camera_offset,
                                        params)
    for draw, seen in ((0.0, True), (1.0, False)):
        builder = DiagramBuilder()
        camera = builder.AddSystem(BlobCamera(params=params, world=world,
                                              camera_offset=robot_geometry.camera_offset))
        source = builder.AddSystem(ConstantVectorSource(pose))
        builder.Connect(source.get_output_port(), camera.GetInputPort("pose"))
        detection = builder.AddSystem(ConstantVectorSource(np.full(len(world.landmarks), draw)))
        builder.Connect(detection.get_output_port(), camera.GetInputPort("detection"))
        simulator = Simulator(builder.Build())
        simulator.AdvanceTo(1.5 / params.rate_hz)         # (updates at 0 and one period)
        m = camera.GetOutputPort("bearings").Eval(
            camera.GetMyContextFromRoot(simulator.get_context()))
        assert m.seq == 1 and m.time == pytest.approx(1.0 / params.rate_hz)
        if seen:
            assert m.ids.tolist() == [index] and phi == pytest.approx(math.radians(-10.2),
                                                                      abs=0.01)
            # a whole pixel of the 320: the bearing within half of one's angle
            assert m.values[0, 0] == pytest.approx(phi, abs=0.5 / camera.focal_px)
        else:
            assert m.ids.tolist() == [] and m.values.shape == (0, 1)
