"""The SICK LMS-211 on its tilting mount: 2D frames that a pitch sweep makes 3D (§2.1).

The model is the device's, as DEVICES.md describes it:

- a field of 100° (40° … 140°) or 180° (0° … 180°), 0° being the scanner's
  right and 90° straight ahead; 1°, 0.5° or 0.25° (0.25° only at 100°);
- the mirror turns at 75 Hz; a finer resolution interlaces 2 or 4
  revolutions, each beam measured at its own time within them;
- the serial line limits the scan rate (a B0 telegram of n values is 10 + 2n
  bytes of 10 bits);
- the 8 m mm mode: ranges in whole millimetres with the data sheet's
  statistical and systematic errors; a beam that meets nothing is the error
  code 0x1FFF (no echo), one that meets something beyond the maximum 0x1FF7,
  never a range; a return from a reflective surface carries the reflector
  level in bits 13–15;
- the pitch follows the sweep profile (−5° … +30° over the paper's 81 frames
  in 10 s) or stays fixed; each beam is cast from the mount pose (from the
  robot's SDF) at its own pitch and the robot's pose at its own time.
"""

import bisect
import dataclasses as dc
import math

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import BasicVector, LeafSystem

from mssr_drake.copying import CheapCopy, freeze
from mssr_drake.raycast import cast_fans, cast_rays
from mssr_drake.scenario import LaserScannerParams, ScenarioError
from mssr_drake.systems.ports import eval_optional
from mssr_drake.world import RobotGeometry, World

MIRROR_HZ = 75.0                 # the LMS 2xx mirror's rotation rate
NO_ECHO = 0x1FFF                 # B0 error codes (8 m mode, mm units)
DAZZLE = 0x1FFE
ABOVE_MAXIMUM = 0x1FF7
RANGE_MASK = 0x1FFF
FLAG_SHIFT = 13
#: How often the simulated scanner samples the robot's pose [s], to place each beam at
#: the pose of its own time (a frame's beams span one to four mirror revolutions).
POSE_SAMPLE_PERIOD = 0.01


def beam_angles(params: LaserScannerParams) -> np.ndarray:
    """The beams' LMS angles [rad], increasing: 40°…140° (100° field) or 0°…180°."""
    fov, res = params.field_of_view_deg, params.angular_resolution_deg
    n = int(round(fov / res)) + 1
    start = 90.0 - fov / 2
    return np.radians(start + res * np.arange(n))


def revolutions(params: LaserScannerParams) -> int:
    """Mirror revolutions per frame: 1 at 1°, 2 at 0.5°, 4 at 0.25° (interlaced)."""
    return int(round(1.0 / params.angular_resolution_deg))


def telegram_bytes(values: int) -> int:
    """Bytes of one B0 telegram: STX ADR LEN(2) CMD INFO(2) 2·n STATUS CRC(2)."""
    return 10 + 2 * values


def min_frame_period(params: LaserScannerParams) -> float:
    """The shortest time between frames [s]: the mirror's, or the line's if slower.

    The scanner sends the latest complete frame when the line is free, so the
    period is a whole number of frame acquisitions.
    """
    acquisition = revolutions(params) / MIRROR_HZ
    line = telegram_bytes(beam_angles(params).size) * 10 / params.baud_rate
    return acquisition * math.ceil(line / acquisition - 1e-9)


def frame_period(params: LaserScannerParams) -> float:
    """The period of the scanner's updates [s] for its mode; refuses an impossible one."""
    shortest = min_frame_period(params)
    if params.mode == "fixed":
        return shortest
    period = params.sweep_duration / (params.sweep_frames - 1)
    if period < shortest - 1e-12:
        raise ScenarioError(
            f"scanner: {params.sweep_frames} frames in {params.sweep_duration:g} s need a frame "
            f"every {period * 1000:.1f} ms, but at {params.baud_rate} baud a "
            f"{beam_angles(params).size}-value frame comes at best every {shortest * 1000:.1f} ms")
    return period


def beam_time_offsets(params: LaserScannerParams) -> np.ndarray:
    """Each beam's time relative to its frame's completion [s] (all ≤ 0).

    Revolution r of the R interlaced ones measures the beams j ≡ r (mod R);
    within a revolution the mirror passes angle a at a / (2π · 75 Hz).
    """
    angles = beam_angles(params)
    R = revolutions(params)
    r = np.arange(angles.size) % R
    return (r + angles / (2 * np.pi)) / MIRROR_HZ - R / MIRROR_HZ


def sweep_pitch(params: LaserScannerParams, t, frame_index):
    """The mount's pitch [rad] at times ``t`` of frame ``frame_index``.

    "sweep": a ramp from pitch_min to pitch_max over the sweep's frames, then
    fixed_pitch; "continuous": up and down ramps; "fixed": fixed_pitch.
    """
    t = np.asarray(t, float)
    lo, hi = math.radians(params.pitch_min_deg), math.radians(params.pitch_max_deg)
    fixed = math.radians(params.fixed_pitch_deg)
    if params.mode == "fixed":
        return np.full(t.shape, fixed)
    T = params.sweep_duration
    u = (t - params.sweep_start_time) / T
    if params.mode == "sweep":
        if frame_index >= params.sweep_frames:
            return np.full(t.shape, fixed)
        return lo + (hi - lo) * np.clip(u, 0.0, 1.0)
    phase = np.mod(u, 2.0)  # continuous: up in [0, 1), down in [1, 2)
    return lo + (hi - lo) * np.where(phase < 1.0, phase, 2.0 - phase)


def encode_ranges(true_range, reflective, params: LaserScannerParams, *, noise=None, bias=0.0):
    """True ranges [m] (inf where nothing was hit) -> (B0 words, ranges [m], reflector levels).

    The measured range is the true one plus the systematic ``bias`` and the
    statistical ``noise`` (both [m]), rounded to whole millimetres. Error
    codes give NaN ranges.
    """
    true_range = np.asarray(true_range, float)
    measured = true_range + bias + (0.0 if noise is None else np.asarray(noise, float))
    mm = np.round(measured * 1000.0)
    no_echo = ~np.isfinite(true_range)
    above = ~no_echo & ((true_range > params.max_range) | (measured > params.max_range)
                        | (mm >= ABOVE_MAXIMUM))
    valid = ~no_echo & ~above
    mm = np.clip(np.where(valid, mm, 0), 0, ABOVE_MAXIMUM - 1).astype(np.uint16)
    level = np.where(valid & np.asarray(reflective, bool), params.reflector_level, 0).astype(np.uint16)
    words = np.where(no_echo, NO_ECHO, np.where(above, ABOVE_MAXIMUM, mm | (level << FLAG_SHIFT)))
    ranges = np.where(valid, mm / 1000.0, np.nan)
    return words.astype(np.uint16), ranges, level.astype(np.uint8)


def decode_words(words):
    """B0 words (8 m mode, mm) -> (ranges [m], NaN for error codes; flag bits 13–15)."""
    words = np.asarray(words, np.uint16)
    distance = words & RANGE_MASK
    error = distance >= ABOVE_MAXIMUM
    return np.where(error, np.nan, distance / 1000.0), np.where(error, 0, words >> FLAG_SHIFT)


def base_transforms(poses):
    """(R_WB (N,3,3), p_WB (N,3)) of planar base poses (N, 3) = (x, y, θ)."""
    poses = np.atleast_2d(np.asarray(poses, float))
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    R = np.zeros((poses.shape[0], 3, 3))
    R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1], R[:, 2, 2] = c, -s, s, c, 1.0
    p = np.column_stack([poses[:, 0], poses[:, 1], np.zeros(poses.shape[0])])
    return R, p


def beam_rays_components(base_poses, pitch, angles, geometry: RobotGeometry):
    """World rays of beams as component tuples ((ox, oy, oz), (dx, dy, dz)).

    ``base_poses`` (..., 3), ``pitch`` (...) and LMS ``angles`` broadcast
    together; beam a leaves the optical centre along sin(a)·x_L − cos(a)·y_L
    (x_L ahead, y_L left), with the mount at ``pitch`` on the base at ``base_poses``.
    """
    poses = np.asarray(base_poses, float)
    o_B, d_B = geometry.laser_rays_in_base(pitch, angles)
    c, s = np.cos(poses[..., 2]), np.sin(poses[..., 2])
    origins = (poses[..., 0] + c * o_B[0] - s * o_B[1], poses[..., 1] + s * o_B[0] + c * o_B[1],
               np.broadcast_to(o_B[2], np.broadcast(c, o_B[2]).shape))
    directions = (c * d_B[0] - s * d_B[1], s * d_B[0] + c * d_B[1],
                  np.broadcast_to(d_B[2], np.broadcast(c, d_B[2]).shape))
    return origins, directions


def beam_rays_W(base_poses, pitch, angles, geometry: RobotGeometry):
    """World rays (origins, unit directions), each (N, 3), of beams at LMS ``angles`` (N,)."""
    origins, directions = beam_rays_components(np.atleast_2d(base_poses), pitch, angles, geometry)
    return np.stack(origins, axis=-1), np.stack(directions, axis=-1)


# Up to this many (beam, primitive) pairs, casting every pair beats the fans' broad phase.
_DENSE_PAIRS = 8192


def cast_frames(world: World, base_poses, pitch, angles, geometry: RobotGeometry, max_range):
    """True ranges and hit indices (F, A) of frames of beams, each beam at its own pose and pitch.

    ``base_poses`` (F, A, 3) and ``pitch`` (F, A) are per beam; the middle
    beam of each frame fixes the nominal fan that steers the broad phase.
    Also returns the beams' world origins and directions as (x, y, z)
    component tuples of (F, A) arrays.
    """
    F, A = pitch.shape
    base_poses = np.broadcast_to(base_poses, (F, A, 3))
    origins, directions = beam_rays_components(base_poses, pitch, angles[None, :], geometry)
    if F * A * len(world.primitives) <= _DENSE_PAIRS:
        # Few (beam, primitive) pairs (one frame in a small world): every pair, densely.
        ranges, hit = cast_rays(world.primitives, np.stack([c.ravel() for c in origins], 1),
                                np.stack([c.ravel() for c in directions], 1),
                                max_range=2 * max_range)
        return ranges.reshape(F, A), hit.reshape(F, A), origins, directions
    mid = A // 2
    R_WB, _ = base_transforms(base_poses[:, mid])
    R_BL, _ = geometry.laser_pose_in_base(pitch[:, mid])
    R_WL = R_WB @ R_BL
    axis_x = -R_WL[:, :, 1]   # 0°: the scanner's right
    axis_y = R_WL[:, :, 0]    # 90°: ahead
    o_mid = np.column_stack([o[:, mid] for o in origins])
    ranges, hit = cast_fans(world.primitives, o_mid, axis_x, axis_y, angles,
                            max_range=2 * max_range, beam_origins=origins,
                            beam_directions=directions)
    return ranges, hit, origins, directions


@dc.dataclass
class LaserScan(CheapCopy):
    """One frame of the LMS as the navigation sees it (sensor values only, no world pose).

    ``words`` are the B0 values the device sends; ``ranges`` [m] are NaN for
    error codes; ``reflector`` the flag bits; every beam has its own time and
    the mount's pitch at that time.
    """

    frame: int = -1
    time: float = float("nan")
    sweep_frame: bool = False          # part of a 3D sweep (not a fixed-pitch frame)
    angles: np.ndarray = dc.field(default_factory=lambda: np.zeros(0))
    beam_times: np.ndarray = dc.field(default_factory=lambda: np.zeros(0))
    pitch: np.ndarray = dc.field(default_factory=lambda: np.zeros(0))
    words: np.ndarray = dc.field(default_factory=lambda: np.zeros(0, np.uint16))
    ranges: np.ndarray = dc.field(default_factory=lambda: np.zeros(0))
    reflector: np.ndarray = dc.field(default_factory=lambda: np.zeros(0, np.uint8))

    def __post_init__(self):
        # A frame is never changed once made: its arrays are frozen, and Drake's copies of
        # the scanner's state share them.
        freeze(*(a for a in (self.angles, self.beam_times, self.pitch, self.words, self.ranges,
                             self.reflector) if isinstance(a, np.ndarray)))


def interpolate_pose_samples(t, times, poses):
    """Poses at times ``t`` interpolated in the samples (``times`` increasing, ``poses``
    (n, 3)), the heading the short way round; held before the first and after the last."""
    poses = np.asarray(poses, float)
    heading = poses[0, 2] + np.concatenate(
        [[0.0], np.cumsum(np.remainder(np.diff(poses[:, 2]) + math.pi, 2 * math.pi) - math.pi)])
    out = np.stack([np.interp(t, times, poses[:, 0]), np.interp(t, times, poses[:, 1]),
                    np.interp(t, times, heading)], axis=-1)
    return out


def interpolate_pose_sample(t: float, samples) -> tuple[float, float, float]:
    """One pose at time ``t`` (a float) interpolated in ``samples``, rows (time, x, y, θ)
    with increasing times, the heading the short way round; held before the first and after
    the last. :func:`interpolate_pose_samples` for one time, in Python floats (the heading
    may differ from it by a whole turn)."""
    rows = samples.tolist() if isinstance(samples, np.ndarray) else samples
    k = bisect.bisect_right([r[0] for r in rows], t)
    if k == 0:
        return tuple(rows[0][1:])
    if k == len(rows):
        return tuple(rows[-1][1:])
    (t0, x0, y0, h0), (t1, x1, y1, h1) = rows[k - 1], rows[k]
    u = (t - t0) / (t1 - t0)
    dh = (h1 - h0 + math.pi) % (2 * math.pi) - math.pi
    return x0 + u * (x1 - x0), y0 + u * (y1 - y0), h0 + u * dh


def interpolate_poses(t, t0, pose0, t1, pose1):
    """Poses at times ``t`` on the straight line from (t0, pose0) to (t1, pose1)."""
    t = np.asarray(t, float)
    if not t1 > t0:
        return np.broadcast_to(np.asarray(pose1, float), t.shape + (3,)).copy()
    u = np.clip((t - t0) / (t1 - t0), 0.0, 1.0)[..., None]
    pose0, pose1 = np.asarray(pose0, float), np.asarray(pose1, float)
    delta = pose1 - pose0
    delta[2] = math.remainder(delta[2], 2 * math.pi)  # the short way round
    return pose0 + u * delta


class TiltingLaserScanner(LeafSystem):
    """The simulated LMS-211 on its tilt mount, casting against the world.

    .. pydrake_system::

        name: TiltingLaserScanner
        input_ports:
        - base_pose
        - range_noise (optional)
        output_ports:
        - scan
        - pitch

    - ``base_pose``: the true (x, y, θ) of the robot's base.
    - ``range_noise``: standard normal samples, one per beam, from a
      ``RandomSource`` (so the noise is seeded by the diagram's random
      context); left unconnected, the ranges carry no statistical noise.
    - ``scan``: the latest :class:`LaserScan` (abstract), held in state.
    - ``pitch``: the mount's pitch now [rad] (what the tilt servo is told).

    An unrestricted periodic update completes a frame at each period: its
    beams are cast at each beam's own time and pitch, from the poses
    interpolated in the base pose sampled every POSE_SAMPLE_PERIOD over the
    frame's revolutions (a turning robot's beams each see it where it was).
    """

    def __init__(self, *, world: World, geometry: RobotGeometry, params: LaserScannerParams,
                 systematic_bias: float = 0.0):
        LeafSystem.__init__(self)
        self.world, self.geometry, self.params = world, geometry, params
        self.bias = float(systematic_bias)
        self.angles = beam_angles(params)
        self.offsets = beam_time_offsets(params)
        self.period = frame_period(params)
        self._pose = self.DeclareVectorInputPort("base_pose", 3)
        self._noise = self.DeclareVectorInputPort("range_noise", self.angles.size)
        self._scan_state = self.DeclareAbstractState(Value(LaserScan()))
        # the frame counter; the base pose sampled as rows (t, x, y, θ), oldest first
        self._memory = self.DeclareDiscreteState(np.array([0.0]))
        self._samples_n = int(math.ceil(-self.offsets.min() / POSE_SAMPLE_PERIOD)) + 2
        self._samples = self.DeclareDiscreteState(
            np.tile([np.nan, 0.0, 0.0, 0.0], self._samples_n))
        self.DeclarePeriodicDiscreteUpdateEvent(POSE_SAMPLE_PERIOD, 0.0, self._sample_pose)
        self.DeclareStateOutputPort("scan", self._scan_state)
        self.DeclareVectorOutputPort("pitch", BasicVector(1), self._calc_pitch)
        offset = params.sweep_start_time if params.mode != "fixed" else 0.0
        self.DeclarePeriodicUnrestrictedUpdateEvent(self.period, offset, self._update)

    def num_beams(self) -> int:
        return int(self.angles.size)

    def _calc_pitch(self, context, output):
        memory = context.get_discrete_state(self._memory).value()
        frame = int(memory[0])
        output.SetAtIndex(0, float(sweep_pitch(self.params, context.get_time(), frame)))

    def _update(self, context, state):
        t = context.get_time()
        memory = context.get_discrete_state(self._memory).value()
        pose = np.array(self._pose.Eval(context))
        if not np.all(np.isfinite(pose)):
            raise ValueError(f"TiltingLaserScanner: base_pose is not finite at t = {t}: {pose}")
        frame = int(memory[0])
        beam_times = t + self.offsets
        samples = context.get_discrete_state(self._samples).value().reshape(-1, 4)
        samples = np.vstack([samples[np.isfinite(samples[:, 0]) & (samples[:, 0] < t)],
                             np.concatenate([[t], pose])])
        poses = interpolate_pose_samples(beam_times, samples[:, 0], samples[:, 1:])
        pitch = sweep_pitch(self.params, beam_times, frame)
        ranges, hit, _, _ = cast_frames(self.world, poses[None], pitch[None], self.angles,
                                        self.geometry, self.params.max_range)
        noise = eval_optional(self._noise, context)
        if noise is not None:
            noise = self.params.range_noise_std * np.asarray(noise)
        reflective = np.where(hit[0] >= 0, self.world.reflective[np.maximum(hit[0], 0)], False)
        words, measured, level = encode_ranges(ranges[0], reflective, self.params, noise=noise,
                                               bias=self.bias)
        scan = LaserScan(frame=frame, time=t,
                         sweep_frame=self.params.mode == "continuous"
                         or (self.params.mode == "sweep" and frame < self.params.sweep_frames),
                         angles=self.angles, beam_times=beam_times, pitch=pitch, words=words,
                         ranges=measured, reflector=level)
        state.get_mutable_abstract_state(int(self._scan_state)).set_value(scan)
        state.get_mutable_discrete_state().get_mutable_vector(int(self._memory)).SetAtIndex(
            0, frame + 1.0)

    def _sample_pose(self, context, discrete_state):
        samples = context.get_discrete_state(self._samples).value()     # rows of 4, flat
        discrete_state.get_mutable_vector(int(self._samples)).SetFromVector(np.concatenate(
            (samples[4:], (context.get_time(),), self._pose.Eval(context))))

    def get_base_pose_input_port(self):
        return self._pose

    def get_range_noise_input_port(self):
        return self._noise
