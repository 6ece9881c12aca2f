"""The simulated SICK LMS-211 on its tilting mount: 2D frames that a pitch sweep makes 3D (§2.1).

The device is the data sheet's (:mod:`mssr_drake.lms`: the beams, the frame timing,
the mm words and the sweep profile); the casting against the world is
:mod:`mssr_drake.systems.station.scanner_math`. Its frames are
:class:`~mssr_drake.messages.LaserScan` messages, as the hardware scanner's are.
"""

import math

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import BasicVector, LeafSystem

from mssr_drake.errors import SignalError
from mssr_drake.lms import beam_angles, beam_time_offsets, encode_ranges, frame_period, sweep_pitch
from mssr_drake.messages import LaserScan
from mssr_drake.numeric import interpolate_poses
from mssr_drake.scenario import LaserScannerParams
from mssr_drake.systems.ports import eval_optional
from mssr_drake.systems.station.people import PeopleInput
from mssr_drake.systems.station.people_math import cast_people, people_at
from mssr_drake.systems.station.scanner_math import cast_frames
from mssr_drake.world import RobotGeometry, World

#: How often the simulated scanner samples the robot's pose [s], to place each beam at
#: the pose of its own time (a frame's beams span one to four mirror revolutions): the
#: controller's period (controller.update_period's default), on its instants. Between two
#: of them the wheels turn at one commanded speed, so the heading interpolated linearly is
#: the true one and the position is off the arc by v ω Δt² / 8, under 0.04 mm at full
#: speed and turn (a 10 ms sampling called the scanner twice as often, for nothing).
POSE_SAMPLE_PERIOD = 0.02


class TiltingLaserScanner(LeafSystem):
    """The simulated LMS-211 on its tilt mount, casting against the world.

    .. pydrake_system::

        name: TiltingLaserScanner
        input_ports:
        - base_pose
        - range_noise (optional)
        - people (optional)
        output_ports:
        - scan
        - pitch

    - ``base_pose``: the true (x, y, θ) of the robot's base.
    - ``range_noise``: standard normal samples, one per beam, from a
      ``RandomSource`` (so the noise is seeded by the diagram's random
      context); left unconnected, the ranges carry no statistical noise.
    - ``people``: the people walking in the world (:class:`~.people.Walkers`' output), when
      ``people`` (their PeopleParams and number) is given: each beam meets each person where
      the person was at the beam's time.
    - ``scan``: the latest :class:`LaserScan` (abstract), held in state.
    - ``pitch``: the mount's pitch now [rad] (what the tilt servo is told).

    An unrestricted periodic update completes a frame at each period: its
    beams are cast at each beam's own time and pitch, from the poses
    interpolated in the base pose sampled every POSE_SAMPLE_PERIOD over the
    frame's revolutions (a turning robot's beams each see it where it was).
    """

    def __init__(self, *, world: World, geometry: RobotGeometry, params: LaserScannerParams,
                 systematic_bias: float = 0.0, people=None):
        LeafSystem.__init__(self)
        self.world, self.geometry, self.params = world, geometry, params
        self.bias = float(systematic_bias)
        self.angles = beam_angles(params)
        self.offsets = beam_time_offsets(params)
        self.period = frame_period(params)
        self._pose = self.DeclareVectorInputPort("base_pose", 3)
        self._noise = self.DeclareVectorInputPort("range_noise", self.angles.size)
        self._people = PeopleInput(self, people)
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
            raise SignalError(f"TiltingLaserScanner: base_pose is not finite at t = {t}: {pose}")
        frame = int(memory[0])
        beam_times = t + self.offsets
        samples = context.get_discrete_state(self._samples).value().reshape(-1, 4)
        samples = np.vstack([samples[np.isfinite(samples[:, 0]) & (samples[:, 0] < t)],
                             np.concatenate([[t], pose])])
        poses = interpolate_poses(beam_times, samples[:, 0], samples[:, 1:])
        pitch = sweep_pitch(self.params, beam_times, frame)
        ranges, hit, origins, directions = cast_frames(self.world, poses[None], pitch[None],
                                                       self.angles, self.geometry,
                                                       self.params.max_range)
        walkers = self._people.states(context)
        if walkers is not None:
            size = self._people.size
            r, _, _ = cast_people(origins[0], directions[0], people_at(walkers, beam_times, t),
                                  size.radius, size.height)
            nearer = r < ranges[0]
            ranges[0, nearer] = r[nearer]
            hit[0, nearer] = -1                 # (a person reflects no more than a wall)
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
