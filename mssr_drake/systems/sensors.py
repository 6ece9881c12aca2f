"""Simulated sensors: the bounded-noise pose of eq. 21–22, and the EKF's sensors.

Wheel encoders, a compass, laser landmarks (from the LMS's reflector returns)
and a colour-blob camera; each a LeafSystem with its own rate and its own
seeded noise, the randomness owned by the framework (DESIGN.md §3).
"""

import dataclasses as dc
import math

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import BasicVector, LeafSystem

from mssr_drake.copying import CheapCopy, freeze
from mssr_drake.scenario import PoseSensorParams
from mssr_drake.systems.ports import eval_optional


def bounded_pose_error(uniform_samples, params: PoseSensorParams):
    """Maps samples u ∈ [0, 1]³ to (ε_X, ε_Y, ε_θ) with |ε| ≤ the bounds (eq. 21)."""
    bounds = np.array([params.noise_bound_position, params.noise_bound_position,
                       params.noise_bound_heading])
    return (2.0 * np.asarray(uniform_samples) - 1.0) * bounds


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


@dc.dataclass
class Measurement(CheapCopy):
    """The latest reading of a sensor: ``values`` (k, m), one row per item seen.

    ``ids`` tell which landmark (camera: its colour signature) a row is, −1
    where the sensor does not know. ``seq`` counts readings (−1: none yet).
    """

    seq: int = -1
    time: float = float("nan")
    values: np.ndarray = dc.field(default_factory=lambda: np.zeros((0, 1)))
    ids: np.ndarray = dc.field(default_factory=lambda: np.zeros(0, np.int64))
    source_frame: int = -1   # the scanner frame it came from (laser landmarks)
    # When each row was measured (default: ``time``): a laser landmark's beams
    # were measured up to a frame's duration before the frame was complete.
    times: np.ndarray | None = None

    def __post_init__(self):
        # A reading is never changed once made: its arrays are frozen, and Drake's copies
        # of a sensor's state share them.
        freeze(*(a for a in (self.values, self.ids, self.times) if isinstance(a, np.ndarray)))

    def row_times(self) -> np.ndarray:
        return np.full(len(self.values), self.time) if self.times is None else self.times


def encoder_ticks(angle, ticks_per_revolution):
    """Whole encoder counts of a wheel angle [rad] (quantisation)."""
    return np.floor(np.asarray(angle) * ticks_per_revolution / (2 * np.pi))


def magnetic_deflection(xy, zones) -> float:
    """The compass deflection [rad] at ``xy``: each zone's, falling linearly to its radius."""
    total = 0.0
    for zone in zones:
        d = math.hypot(xy[0] - zone["p_W"][0], xy[1] - zone["p_W"][1])
        if d < zone["radius"]:
            total += math.radians(zone["deflection_deg"]) * (1 - d / zone["radius"])
    return total


def cluster_reflector_returns(ranges, angles, reflector, pitch, *, gap, landmark_radius,
                              beam_times=None, geometry=None, reference=(0.0, 0.0)):
    """Laser landmarks from one frame: runs of neighbouring beams with reflector bits whose
    ranges differ by less than ``gap``. Returns (k, 2) rows (r, ψ) of each post's centre
    (``landmark_radius`` is the posts') in the horizontal plane, seen from the point
    ``reference`` (x, y) of the base frame: the EKF's LRF offset; and each cluster's mean
    beam time (if ``beam_times`` is given).

    With the robot's ``geometry``, each return is placed in the base frame along its own
    3D ray (the mount pitched by its own ``pitch``), so a tilted scanner's landmarks are
    right too; without it the beams are taken as level, from ``reference``.
    """
    ranges = np.asarray(ranges, float)
    hits = (np.asarray(reflector) > 0) & np.isfinite(ranges)
    if geometry is not None:
        o_B, d_B = geometry.laser_rays_in_base(pitch, angles)
        x = o_B[0] + ranges * d_B[0] - reference[0]
        y = o_B[1] + ranges * d_B[1] - reference[1]
    else:
        x = ranges * np.sin(angles)
        y = -ranges * np.cos(angles)
    out, times = [], []
    j, n = 0, len(ranges)
    while j < n:
        if not hits[j]:
            j += 1
            continue
        k = j
        while k + 1 < n and hits[k + 1] and abs(ranges[k + 1] - ranges[k]) < gap:
            k += 1
        mx, my = float(np.mean(x[j:k + 1])), float(np.mean(y[j:k + 1]))
        # A beam that meets a post of radius a at a lateral offset u from its centre
        # returns a − √(a² − u²) short of it, a(1 − π/4) on average over u: so
        # the centre lies a·π/4 behind the mean return.
        r = math.hypot(mx, my) + landmark_radius * np.pi / 4
        out.append((r, math.atan2(my, mx)))
        if beam_times is not None:
            times.append(float(np.mean(beam_times[j:k + 1])))
        j = k + 1
    return np.array(out, dtype=float).reshape(-1, 2), np.array(times, dtype=float)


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
        # The first count at t = period: the speed input at an update time is the one
        # the wheels turned at over the period just ended, and before t = 0 they stood.
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, self.period, self._update)

    def _update(self, context, discrete_state):
        # encoder_ticks and the noise of eq. 7 per wheel, in Python floats (a hot path)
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
            out[2 + k] = float(math.floor(out[k] * tpr / (2 * math.pi)))
            out[4 + k] = (out[2 + k] - state[2 + k]) * (2 * math.pi / tpr) / dt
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
        return np.array([[math.remainder(theta, 2 * math.pi)]]), np.array([-1])


class LaserLandmarkDetector(LeafSystem):
    """Reflective landmarks in the LMS's frames: (r, ψ) of each reflector cluster (§3).

    .. pydrake_system::

        name: LaserLandmarkDetector
        input_ports:
        - scan
        output_ports:
        - landmarks

    It reads the scanner's frames as the hardware would send them (ranges,
    angles, reflector bits, pitch), so it runs on the real LMS unchanged.
    """

    def __init__(self, *, params, period, geometry=None, reference=(0.0, 0.0)):
        LeafSystem.__init__(self)
        from mssr_drake.systems.scanner import LaserScan

        self.params, self.geometry, self.reference = params, geometry, tuple(reference)
        self._scan = self.DeclareAbstractInputPort("scan", Value(LaserScan()))
        self._state = self.DeclareAbstractState(Value(Measurement(values=np.zeros((0, 2)))))
        self.DeclareStateOutputPort("landmarks", self._state)
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._update)

    def _update(self, context, state):
        old = context.get_abstract_state(int(self._state)).get_value()
        scan = self._scan.Eval(context)
        if scan.frame < 0 or scan.frame == old.source_frame:
            return
        values, times = cluster_reflector_returns(
            scan.ranges, scan.angles, scan.reflector, scan.pitch, gap=self.params.cluster_gap,
            landmark_radius=self.params.landmark_radius, beam_times=scan.beam_times,
            geometry=self.geometry, reference=self.reference)
        state.get_mutable_abstract_state(int(self._state)).set_value(
            Measurement(seq=old.seq + 1, time=float(scan.time), values=values,
                        ids=np.full(values.shape[0], -1), source_frame=scan.frame, times=times))


def landmarks_in_view(world, pose, camera_offset, params) -> list[tuple[int, float]]:
    """(index, bearing φ [rad]) of each of the world's coloured landmarks that a camera at
    ``camera_offset`` (x, y, z in the base frame) on a base at ``pose`` sees: within its
    range and field of view, and with nothing in front of it."""
    from mssr_drake.raycast import cast_rays

    c, s = math.cos(pose[2]), math.sin(pose[2])
    cam = np.array([pose[0] + c * camera_offset[0] - s * camera_offset[1],
                    pose[1] + s * camera_offset[0] + c * camera_offset[1], camera_offset[2]])
    half_fov = math.radians(params.horizontal_fov_deg) / 2
    half_vfov = math.radians(params.vertical_fov_deg) / 2
    seen = []
    for j, landmark in enumerate(world.landmarks):
        delta = landmark["p_W"] - cam
        distance = float(np.linalg.norm(delta))
        phi = math.remainder(math.atan2(delta[1], delta[0]) - pose[2], 2 * math.pi)
        elevation = math.atan2(delta[2], math.hypot(delta[0], delta[1]) * math.cos(phi))
        if distance > params.max_range or abs(phi) > half_fov or abs(elevation) > half_vfov:
            continue
        hit_range, _ = cast_rays(world.primitives, cam[None], (delta / distance)[None],
                                 max_range=distance)
        if hit_range[0] < distance - 0.15:   # something stands in front of it
            continue
        seen.append((j, phi))
    return seen


class BlobCamera(_MeasurementSensor):
    """A Pixy-like camera: the bearing φ to each coloured landmark in view (§3).

    .. pydrake_system::

        name: BlobCamera
        input_ports:
        - pose
        - noise (optional)
        - detection (optional)
        output_ports:
        - bearings

    A landmark is seen when it is within the field of view and range, the
    line of sight to it is free (cast against the world), and a uniform draw
    falls under the detection probability; its image column carries the pixel
    noise, and φ is read back from the column through the pinhole model.
    """

    def __init__(self, *, params, world, camera_offset):
        _MeasurementSensor.__init__(self, rate_hz=params.rate_hz, name="bearings")
        self.params, self.world = params, world
        self.offset = np.asarray(camera_offset, float)   # (x, y, z) in the base frame
        n = max(1, len(world.landmarks))
        self._noise = self.DeclareVectorInputPort("noise", n)
        self._detect = self.DeclareVectorInputPort("detection", n)
        self.focal_px = (params.width_px / 2) / math.tan(math.radians(params.horizontal_fov_deg) / 2)

    def measure(self, context, pose):
        p = self.params
        rows, ids = [], []
        noise = self._noise.Eval(context) if self._noise.HasValue(context) else None
        detect = self._detect.Eval(context) if self._detect.HasValue(context) else None
        for j, phi in landmarks_in_view(self.world, pose, self.offset, p):
            if detect is not None and detect[j] > p.detection_probability:
                continue
            column = self.focal_px * math.tan(phi)
            if noise is not None:
                column += p.pixel_noise_std * float(noise[j])
            column = round(column)            # a blob's centre in whole pixels
            rows.append([math.atan2(column, self.focal_px)])
            ids.append(j)
        return np.array(rows, float).reshape(-1, 1), np.array(ids, np.int64)
