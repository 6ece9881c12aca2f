"""The simulated sensors: the bounded-noise pose of eq. 21–22, and the EKF's sensors.

Wheel encoders, a compass and a colour-blob camera; each a LeafSystem with its own
rate and its own seeded noise, the randomness owned by the framework
(docs/architecture.md, conventions).
Their math is :mod:`mssr_drake.systems.station.sensors_math`. (The laser landmarks
are not a sensor of their own: the navigation finds them in the scanner's frames.)
"""

import math

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import BasicVector, LeafSystem

from mssr_drake.messages import Measurement
from mssr_drake.numeric import FLOAT, TWO_PI, wrap_angle
from mssr_drake.scenario import PoseSensorParams
from mssr_drake.systems.ports import eval_optional
from mssr_drake.systems.station.people import PeopleInput
from mssr_drake.systems.station.sensors_math import (
    bounded_pose_error,
    encoder_ticks,
    focal_length_px,
    landmarks_in_view,
    magnetic_deflection,
)


class BoundedNoisePoseSensor(LeafSystem):
    """Measures the pose as the true pose plus a bounded error (eq. 21–22).

    .. pydrake_system::

        name: BoundedNoisePoseSensor
        input_ports:
        - pose
        - uniform_noise
        output_ports:
        - pose_measured

    ``uniform_noise`` comes from a ``RandomSource`` (kUniform, 3 values, one
    sample per ``params.sample_period``), so the noise is seeded by the
    diagram's random context and held between samples.
    """

    def __init__(self, *, params: PoseSensorParams):
        LeafSystem.__init__(self)
        self.params = params
        self._pose = self.DeclareVectorInputPort("pose", 3)
        self._noise = self.DeclareVectorInputPort("uniform_noise", 3)
        self.DeclareVectorOutputPort(
            "pose_measured", BasicVector(3), self._calc,
            prerequisites_of_calc={self.input_port_ticket(self._pose.get_index()),
                                   self.input_port_ticket(self._noise.get_index())})

    def _calc(self, context, output):
        output.SetFromVector(self._pose.Eval(context)
                             + bounded_pose_error(self._noise.Eval(context), self.params))


# ---------------------------------------------------------------------------
# The EKF's sensors. Each is a LeafSystem with its own rate; its noise comes
# from RandomSource inputs (seeded by the diagram's random context). A
# correction sensor holds its latest Measurement (abstract state) with a
# sequence number, so that the EKF applies each one once, when it arrives.


class WheelEncoders(LeafSystem):
    """Quantised wheel encoders with eq. 7's random wheel-speed noise.

    .. pydrake_system::

        name: WheelEncoders
        input_ports:
        - wheel_speed
        - noise (optional)
        output_ports:
        - wheel_speed_measured

    ``wheel_speed``: the speeds the wheels really turn at (the plant's).
    Every period the measured wheel angles advance by the true increment plus
    a normal error of variance δ·ω²·Δt² (``noise``: two standard normals per
    period), and the output is the change of whole ticks over the period, as
    (ω_R, ω_L) [rad/s] — what odometry (eq. 2) integrates.
    """

    def __init__(self, *, params):
        LeafSystem.__init__(self)
        self.params = params
        self.period = 1.0 / params.rate_hz
        self._speed = self.DeclareVectorInputPort("wheel_speed", 2)
        self._noise = self.DeclareVectorInputPort("noise", 2)
        # measured angles (2), ticks (2), output speeds (2)
        self._state = self.DeclareDiscreteState(6)
        self.DeclareVectorOutputPort(
            "wheel_speed_measured", BasicVector(2),
            lambda context, out: out.SetFromVector(
                context.get_discrete_state(self._state).value()[4:6]),
            prerequisites_of_calc={self.discrete_state_ticket(self._state)})
        # The speed input at an update time is the one the wheels turned at over the period
        # just ended (the first, at t = 0, counts nothing: before it they stood). The offset
        # is 0, as the motor commands' updates have it: an event at offset + k·period lands
        # on the commands' k'·period only if the two are computed alike — with the offset
        # one period, 0.02 + 2 × 0.02 is 0.06000000000000001, one ulp after the commands'
        # 0.06, and that count read the next period's command.
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)

    def _update(self, context, discrete_state):
        # the noise of eq. 7 and the ticks per wheel, in Python floats (a hot path)
        p = self.params
        state = context.get_discrete_state(self._state).value().tolist()
        omega = self._speed.Eval(context).tolist()
        dt = self.period
        noise = eval_optional(self._noise, context) if p.wheel_speed_noise_delta > 0 else None
        noise = noise.tolist() if noise is not None else None
        scale = math.sqrt(p.wheel_speed_noise_delta) if noise is not None else 0.0
        tpr = p.ticks_per_revolution
        out = [0.0] * 6
        for k in range(2):
            increment = omega[k] * dt
            if noise is not None:
                increment = increment + scale * abs(omega[k]) * dt * noise[k]
            out[k] = state[k] + increment
            out[2 + k] = float(encoder_ticks(out[k], tpr, FLOAT))
            out[4 + k] = (out[2 + k] - state[2 + k]) * (TWO_PI / tpr) / dt
        discrete_state.get_mutable_vector(self._state).SetFromVector(out)


class _MeasurementSensor(LeafSystem):
    """A sensor that holds its latest Measurement; subclasses compute it."""

    def __init__(self, *, rate_hz, name):
        LeafSystem.__init__(self)
        self.period = 1.0 / rate_hz
        self._pose = self.DeclareVectorInputPort("pose", 3)
        self._state = self.DeclareAbstractState(Value(Measurement()))
        self.DeclareStateOutputPort(name, self._state)
        self.DeclarePeriodicUnrestrictedUpdateEvent(self.period, 0.0, self._update)

    def _update(self, context, state):
        old = context.get_abstract_state(int(self._state)).get_value()
        pose = np.asarray(self._pose.Eval(context))
        values, ids = self.measure(context, pose)
        state.get_mutable_abstract_state(int(self._state)).set_value(
            Measurement(seq=old.seq + 1, time=context.get_time(), values=values, ids=ids))


class Compass(_MeasurementSensor):
    """An HMR3000-like compass: θ plus bias, noise and the world's magnetic deflection.

    .. pydrake_system::

        name: Compass
        input_ports:
        - pose
        - noise (optional)
        output_ports:
        - heading
    """

    def __init__(self, *, params, zones=()):
        _MeasurementSensor.__init__(self, rate_hz=params.rate_hz, name="heading")
        self.params, self.zones = params, list(zones)
        self._noise = self.DeclareVectorInputPort("noise", 1)

    def measure(self, context, pose):
        theta = pose[2] + math.radians(self.params.bias_deg) + magnetic_deflection(pose, self.zones)
        if self._noise.HasValue(context):
            theta += math.radians(self.params.noise_std_deg) * float(self._noise.Eval(context)[0])
        return np.array([[wrap_angle(float(theta), FLOAT)]]), np.array([-1])


class BlobCamera(_MeasurementSensor):
    """A Pixy-like camera: the bearing φ to each coloured landmark in view (§3).

    .. pydrake_system::

        name: BlobCamera
        input_ports:
        - pose
        - noise (optional)
        - detection (optional)
        - people (optional)
        output_ports:
        - bearings

    A landmark is seen when it is within the field of view and range, the
    line of sight to it is free (cast against the world), and a uniform draw
    falls under the detection probability; its image column carries the pixel
    noise, and φ is read back from the column through the pinhole model.
    """

    def __init__(self, *, params, world, camera_offset, people=None):
        _MeasurementSensor.__init__(self, rate_hz=params.rate_hz, name="bearings")
        self.params, self.world = params, world
        self.offset = np.asarray(camera_offset, float)   # (x, y, z) in the base frame
        n = max(1, len(world.landmarks))
        self._noise = self.DeclareVectorInputPort("noise", n)
        self._detect = self.DeclareVectorInputPort("detection", n)
        self.focal_px = focal_length_px(params.width_px, params.horizontal_fov_deg)
        # (the people walking in the world stand in front of a landmark as a wall does)
        self._people = PeopleInput(self, people)

    def measure(self, context, pose):
        p = self.params
        rows, ids = [], []
        noise = self._noise.Eval(context) if self._noise.HasValue(context) else None
        detect = self._detect.Eval(context) if self._detect.HasValue(context) else None
        people, walkers = None, self._people.states(context)
        if walkers is not None:
            people = (walkers[:, :2], self._people.size.radius, self._people.size.height)
        for j, phi in landmarks_in_view(self.world, pose, self.offset, p, people):
            if detect is not None and detect[j] > p.detection_probability:
                continue
            column = self.focal_px * math.tan(phi)
            if noise is not None:
                column += p.pixel_noise_std * float(noise[j])
            column = round(column)            # a blob's centre in whole pixels
            rows.append([math.atan2(column, self.focal_px)])
            ids.append(j)
        return np.array(rows, float).reshape(-1, 1), np.array(ids, np.int64)
