"""Localization on the known map by the laser alone, as a LeafSystem: the MapLocalizer
(docs/localization.md).

Tracking, it matches each LMS frame to the map round the EKF's estimate at the frame's time
and hands the EKF the matched pose with its covariance (the EKF fuses it as one more sensor,
χ² gated). With no pose — not told where it starts, or lost — it searches the map: a particle
filter (AMCL's class: KLD sampling, the likelihood field, augmented MCL, low-variance
resampling) into which a global branch-and-bound matcher injects the poses that fit the
frames of the last seconds best, until one pose holds the filter's weight, the matcher
confirms it, and no other place of the map explains the frames nearly as well; it then sets
the EKF's estimate there (a relocalization) and tracks again. Its state says which:
``tracking``, ``global``, ``ambiguous`` (several places fit: similar rooms, a symmetric
corridor) or ``lost`` (the frames stopped fitting the map where the estimate is). The math
is :mod:`~mssr_drake.systems.navigation.localization_math` and
:mod:`~mssr_drake.systems.navigation.particle_filter_math`.
"""

import dataclasses as dc
import math

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import BasicVector, LeafSystem

from mssr_drake.copying import CheapCopy, freeze
from mssr_drake.messages import (
    AMBIGUOUS,
    GLOBAL,
    LOST,
    TRACKING,
    LaserScan,
    LocalizationStatus,
    PoseMeasurement,
)
from mssr_drake.numeric import wrap_angle
from mssr_drake.scenario import LocalizationParams
from mssr_drake.systems.navigation import localization_math as lm
from mssr_drake.systems.navigation import particle_filter_math as pf
from mssr_drake.world import RobotGeometry


@dc.dataclass
class LocalizerState(CheapCopy):
    """The localizer's state: its mode, the last frame it took, its outputs (the last match
    and relocalization), its counters, and while it searches, the particles and the frames
    of the last seconds (as points in the estimate's frame, rows x, y, frame time)."""

    mode: int = TRACKING
    last_frame: int = -1
    match: PoseMeasurement = dc.field(default_factory=PoseMeasurement)
    relocalization: PoseMeasurement = dc.field(default_factory=PoseMeasurement)
    score: float = math.nan
    points: int = 0
    match_time: float = math.nan
    bad_frames: int = 0
    rejected_seen: int = 0       # the EKF's refusals of the matches, when last looked at
    accepted_seen: int = 0
    refused_in_a_row: int = 0
    # the last frames' corrections (the match in the estimate's frame: dx, dy, dθ), for the
    # local reset: a drift is one correction, frame after frame
    corrections: tuple = ()
    # whether the last frame matched fitted the map at the estimate itself (its refused
    # matches then the matcher's mistake, people in the way, not the estimate's)
    fits_at_estimate: bool = True
    good_in_a_row: int = 0       # frames matched with a good score, in a row
    # the estimate (x, y, θ) at the last frame that fitted: a robot that has not moved from
    # there since is not lost by frames that do not fit (STILL_M, STILL_DEG)
    fit_pose: tuple = ()
    # the last frame judged had more than MAX_SHORT_SHARE of its points short of the map's
    # walls (people crowding round the robot), not through them
    crowded: bool = False
    typical_score: float = math.nan    # the running mean of the scores of the frames that fit
    # the estimate set to a match once (the EKF refused good matches): not again until the
    # matches are taken again
    reset_locally: bool = False
    # told where it starts: the first frames checked against the whole map (START_CHECK_S),
    # and whether they fitted elsewhere decisively better (the map's frame is not the world's)
    start_checked: bool = False
    start_mismatch: bool = False
    # the search
    particles: np.ndarray = dc.field(default_factory=lambda: np.zeros((0, 5)))
    weights: np.ndarray = dc.field(default_factory=lambda: np.zeros(0))
    w_slow: float = 0.0
    w_fast: float = 0.0
    last_pose: np.ndarray | None = None       # the estimate at the last searched frame
    memory: np.ndarray = dc.field(default_factory=lambda: np.zeros((0, 5)))  # (x, y, t, ux, uy)
    last_global_search: float = -math.inf
    last_confirm: float = -math.inf          # (a mode is confirmed once a search period)
    modes: int = 0
    best_weight: float = math.nan
    explore: np.ndarray = dc.field(default_factory=lambda: np.full(2, np.nan))
    rng: np.random.Generator | None = None
    # what happened, for the run's summary: the times each mode began
    transitions: tuple = ()
    losses: int = 0


#: Half the window over which the odometry gives the robot's motion between a frame's beams
#: (two encoder periods either side of the frame's middle) [s].
DESKEW_WINDOW = 0.04
#: Told where it starts, the localizer checks the first frames of this long [s] against the
#: whole map.
START_CHECK_S = 2.0
#: A search concludes on the frames of this long at least [s] (not on the first one or two).
CONFIRM_AFTER_S = 1.5
#: The largest uncertainty (1σ, m, deg) a pose found may have, in any direction, to be taken.
RELOCALIZED_BOUND = (0.15, 3.0)
#: A frame fits the map when its score is at least this share of the run's typical one (and
#: at least ``accept_fraction``); the typical score follows the fitting frames at this rate.
TYPICAL_SHARE = 0.75
TYPICAL_RATE = 0.05
#: A frame that does not fit is judged again on its returns less the short ones
#: (:func:`~localization_math.short_returns`: people in front of the walls), when these
#: are at most this share of its points and the rest are ``min_points`` at least: people
#: crowding round a robot that stands block half its beams. A robot carried elsewhere, its
#: returns placed from the wrong pose, has returns through walls, which count against it.
MAX_SHORT_SHARE = 0.7
#: ... and the rest then fit at least this share of the run's typical score (a clear view's).
RESCUED_SHARE = 0.9
#: The estimate is set to a match that the EKF refuses only for a correction this small (a
#: drift) [m, deg]: a larger one is a robot moved, and the map is searched again.
LOCAL_RESET_M = 0.15
LOCAL_RESET_DEG = 5.0
#: ... and only where the last frames' corrections agree within this [m, deg]: a drift is
#: the same correction frame after frame; people standing where the map has a jamb or a
#: wall's end pull the match a different way each frame (and fool it with a sharp peak).
LOCAL_RESET_SPREAD_M = 0.05
LOCAL_RESET_SPREAD_DEG = 2.0
#: The EKF refusing this many times ``lost_frames`` matches in a row, the localizer is lost
#: even where the frames fit at the estimate (people fooled the matcher for 23 frames in a
#: study; an estimate 10-20 cm off along a corridor may fit its frames too).
REFUSED_LOST = 5
#: A robot whose estimate has moved less than this [m, deg] since the last frame that fitted
#: at the estimate is not lost by frames with more than MAX_SHORT_SHARE of their points short
#: of the walls (they are not counted against it), nor by REFUSED_LOST refusals then: its
#: wheels have not moved, people round it have (walkers crowding round a robot that stood
#: waiting for a way, on the bench's building route, stopped most of its beams short: it took
#: itself for lost and searched the map for minutes from the pose it had). A robot carried off
#: while it stood has its returns through the walls, not short of them: lost as before;
#: moving, a robot is judged on every frame; a match that fits elsewhere and not at the
#: estimate makes it lost even standing.
STILL_M, STILL_DEG = 0.05, 2.0


class MapLocalizer(LeafSystem):
    """Tracks the robot on the known map, and finds it there when it does not know where it is.

    .. pydrake_system::

        name: MapLocalizer
        input_ports:
        - scan
        - ekf_state
        output_ports:
        - map_match
        - relocalization
        - localization_status
        - localizer_state

    - ``scan``: the scanner's :class:`~mssr_drake.messages.LaserScan`.
    - ``ekf_state``: the EKF's :class:`~mssr_drake.systems.navigation.ekf.EkfState` (the prior
      at each frame's time, and the odometry's motion between the frame's beams).
    - ``map_match``: the last match (:class:`~mssr_drake.messages.PoseMeasurement`), for the
      EKF; ``relocalization``: the last pose found globally, for the EKF.
    - ``localization_status``: a :class:`~mssr_drake.messages.LocalizationStatus` vector.
    - ``localizer_state``: the whole :class:`LocalizerState`.

    It updates at the scanner's ``period``, half a period after the scanner (``offset``), and
    takes in each new frame once. ``wants_match``: the EKF's rule for the matches it uses
    (:meth:`~mssr_drake.systems.navigation.ekf.Ekf.wants_map_match`, called with the EKF's
    state and the last match's covariance): a frame whose match it would not take — too near
    the last one it took — and that fits the map at the estimate is not matched (None: every
    frame is matched).
    """

    def __init__(self, *, field: lm.LikelihoodField, params: LocalizationParams,
                 geometry: RobotGeometry, period: float, offset: float, max_range: float,
                 range_noise_std: float, mode: str = "tracking", seed: int = 0,
                 wants_match=None):
        LeafSystem.__init__(self)
        self.wants_match = wants_match
        self.field, self.params, self.geometry = field, params, geometry
        self.max_range, self.noise_floor = max_range, max(range_noise_std, 1e-3)
        self.band = (params.height_band_min, params.height_band_max)
        (ox, oy, _), _ = geometry.laser_rays_in_base(np.zeros(1), np.full(1, math.pi / 2))
        self.sensor_B = (float(ox[0]), float(oy[0]))      # the laser, on the robot (x, y)
        self.search = lm.GlobalSearch(field)
        self.pf_table = field.scores_for(params.particle_sigma_hit)
        self.pf_packed = pf.pack_field(self.pf_table, field.normals)
        self.pf_low = float(lm.beam_log_likelihood(lm.MAX_FIELD_DISTANCE,
                                                   params.particle_sigma_hit, field.z_hit,
                                                   field.z_rand, field.max_range))
        self._scan = self.DeclareAbstractInputPort("scan", Value(LaserScan()))
        self._ekf = self.DeclareAbstractInputPort("ekf_state", Value(object()))
        initial = LocalizerState(mode=TRACKING if mode == "tracking" else GLOBAL,
                                 start_checked=mode != "tracking",
                                 rng=np.random.default_rng([seed, 0x4D434C]),  # "MCL"
                                 transitions=((0.0, TRACKING if mode == "tracking" else GLOBAL),))
        self._state = self.DeclareAbstractState(Value(initial))
        ticket = {self.abstract_state_ticket(self._state)}
        self.DeclareAbstractOutputPort("map_match", lambda: Value(PoseMeasurement()),
                                       lambda c, o: o.set_value(self._get(c).match),
                                       prerequisites_of_calc=ticket)
        self.DeclareAbstractOutputPort("relocalization", lambda: Value(PoseMeasurement()),
                                       lambda c, o: o.set_value(self._get(c).relocalization),
                                       prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("localization_status",
                                     BasicVector(len(LocalizationStatus._fields)),
                                     self._calc_status, prerequisites_of_calc=ticket)
        self.DeclareStateOutputPort("localizer_state", self._state)
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, offset, self._update)

    def _get(self, context) -> LocalizerState:
        return context.get_abstract_state(int(self._state)).get_value()

    def _calc_status(self, context, out):
        s = self._get(context)
        out.SetFromVector(LocalizationStatus(
            state=s.mode, score=s.score, points=s.points, particles=len(s.particles),
            modes=s.modes, best_weight=s.best_weight,
            relocalizations=max(s.relocalization.seq + 1, 0), match_time=s.match_time,
            explore_x=s.explore[0], explore_y=s.explore[1]))

    # --- a frame

    def _frame(self, scan: LaserScan, ekf):
        """The frame's points in the robot's frame at the frame's time (the odometry's motion
        between its beams taken out), their range directions, and the EKF's prior then:
        (points, directions, x_then (the augmented state), P_then)."""
        t_ref = float(scan.time)
        x_then, J = ekf.state_at(t_ref)
        P_then = J @ ekf.P @ J.T
        # The motion between the beams (a frame lasts 13–53 ms): the robot's twist in its own
        # frame, from the odometry over DESKEW_WINDOW about the frame's middle — over the
        # frame alone, one encoder tick would be a large part of the motion measured.
        times = np.asarray(scan.beam_times, float)
        middle = float(times.mean()) if len(times) else t_ref
        twist = _relative(ekf.odometry_at(middle - DESKEW_WINDOW),
                          ekf.odometry_at(middle + DESKEW_WINDOW)) / (2 * DESKEW_WINDOW)
        relative = (times - t_ref)[:, None] * twist[None, :]
        points, directions, _ = lm.frame_points(scan, relative, self.geometry,
                                                band=self.band, max_range=self.max_range)
        return points, directions, x_then, P_then

    def _update(self, context, state):
        s = state.get_mutable_abstract_state(int(self._state)).get_mutable_value()
        scan = self._scan.Eval(context)
        if scan.frame <= s.last_frame or scan.frame < 0 or not len(scan.ranges):
            return
        s.last_frame = scan.frame
        ekf = self._ekf.Eval(context)
        points, directions, x_then, P_then = self._frame(scan, ekf)
        now = context.get_time()
        if s.mode == TRACKING:
            self._track(s, scan, ekf, points, directions, x_then, P_then, now)
        else:
            self._search(s, scan, points, directions, x_then, now)

    # --- tracking

    def _track(self, s, scan, ekf, points, directions, x_then, P_then, now):
        p = self.params
        # The EKF's refusals of the matches since the last frame (its χ² gate): a run of them
        # says the estimate and the map disagree, as low scores do.
        counts = ekf.counts.get("map_match")
        if counts is not None:
            if counts.rejected > s.rejected_seen:
                s.refused_in_a_row += counts.rejected - s.rejected_seen
            if counts.accepted > s.accepted_seen:
                s.refused_in_a_row = 0
            s.rejected_seen, s.accepted_seen = counts.rejected, counts.accepted
        if len(points) < p.min_points:
            return                              # too little of this frame in the band
        if not s.start_checked:
            self._check_start(s, points, directions, x_then[:3], float(scan.time), now)
            if s.mode != TRACKING:
                return
        keep = lm.thin_points(len(points), p.max_points)
        points, directions = points[keep], directions[keep]
        here = None                     # (the frame's score at the estimate, once a frame)
        if self.wants_match is not None and s.match.seq >= 0 \
                and not self.wants_match(ekf, s.match.covariance):
            # A match the EKF would not take: the frame scored at the estimate. Where it fits,
            # that is all (for the lost check); where it does not (people in the way, a robot
            # carried off), it is matched as every frame was, and judged on the match.
            here = self._score_at(points, directions, x_then[:3])
            if self._fits_among_people(s, here, points, directions, x_then[:3]):
                s.fits_at_estimate = True
                s.corrections = ()         # (a drift's corrections are those in a row)
                s.score, s.points, s.match_time = here, len(points), float(scan.time)
                self._count(s, True, x_then, at_estimate=True)
                self._check_lost(s, now, x_then)
                return
        match = self.match_near(points, directions, x_then[:3], P_then[:3, :3])
        s.score, s.points, s.match_time = match.score, match.points, float(scan.time)
        fits = self._fits_among_people(s, match.score, points, directions, match.pose)
        # (the frame fits at the estimate: its match fits, and the EKF takes the matches)
        self._count(s, fits, x_then, at_estimate=fits and not s.refused_in_a_row)
        if fits and self._fits(s, match.score):     # (the typical score: of a clear view)
            s.typical_score = (match.score if not math.isfinite(s.typical_score) else
                               s.typical_score + TYPICAL_RATE * (match.score - s.typical_score))
            s.match = dc.replace(match, seq=s.match.seq + 1, time=float(scan.time),
                                 source_frame=scan.frame)
        refused = s.refused_in_a_row >= p.lost_frames // 2
        correction = _relative(x_then[:3], match.pose)
        s.corrections = (s.corrections + (tuple(correction),))[-self._drift_frames:]
        small = (math.hypot(correction[0], correction[1]) <= LOCAL_RESET_M
                 and abs(correction[2]) <= math.radians(LOCAL_RESET_DEG)
                 # (and measured in every direction: along a corridor's axis the match says
                 # nothing, and the reset would take the estimate's own knowledge away)
                 and lm.constrained(match.covariance, position=RELOCALIZED_BOUND[0],
                                    heading=math.radians(RELOCALIZED_BOUND[1])))
        if s.refused_in_a_row:
            # (the EKF refuses the matches: is it the estimate, or the matcher, that is off?)
            if here is None:
                here = self._score_at(points, directions, x_then[:3])
            s.fits_at_estimate = self._fits_among_people(s, here, points, directions,
                                                         x_then[:3])
        else:
            s.fits_at_estimate = True
        if refused and fits and small and s.good_in_a_row >= p.lost_frames // 2 \
                and self._one_correction(s) and not s.reset_locally:
            # The frames fit the map well, match after match, a little off the estimate, and
            # the EKF's gate refuses them: the estimate has drifted beyond its own covariance
            # (odometry worse than its model), not the robot off the map. The estimate is set
            # to the match.
            s.relocalization = dc.replace(s.match, seq=s.relocalization.seq + 1)
            s.reset_locally = True
            s.refused_in_a_row = 0
            s.corrections = ()
            return
        self._check_lost(s, now, x_then)

    def _fits(self, s, score: float) -> bool:
        """A frame fits when enough of its points lie on the map's walls, and not far fewer
        than the run's own frames do (a map that is not quite the building keeps its typical
        score below 1; a robot carried elsewhere finds the walls of a similar room at best)."""
        typical = s.typical_score if math.isfinite(s.typical_score) else score
        return score >= max(self.params.accept_fraction, TYPICAL_SHARE * typical)

    def _fits_among_people(self, s, score: float, points, directions, pose) -> bool:
        """:meth:`_fits`, or, failing, fits on the returns left when the short ones are
        taken out (at most MAX_SHORT_SHARE of them): a frame half of whose beams people
        stop short of the walls fits where the rest lie on them."""
        s.crowded = False
        if self._fits(s, score):
            return True
        short = np.count_nonzero(lm.short_returns(self.field, points, directions, pose,
                                                  self.sensor_B))
        s.crowded = short > MAX_SHORT_SHARE * len(points)
        if short == 0 or s.crowded or len(points) - short < self.params.min_points:
            return False
        rest = score * len(points) / (len(points) - short)
        # (the rest as well as a clear view's: a robot carried off fits partly by chance)
        typical = s.typical_score if math.isfinite(s.typical_score) else rest
        return self._fits(s, rest) and rest >= RESCUED_SHARE * typical

    def _score_at(self, points, directions, pose) -> float:
        """The frame's share of points on the map's walls with the robot at ``pose``."""
        return lm.inliers_at(self.field, points, directions, pose) / len(points)

    @property
    def _drift_frames(self) -> int:
        """How many frames' corrections in a row make a drift (``lost_frames`` // 2)."""
        return max(self.params.lost_frames // 2, 1)

    def _one_correction(self, s) -> bool:
        """Whether the last frames' corrections (:attr:`_drift_frames` of them) are one
        correction: a drift of the estimate, not a matcher pulled about by people."""
        if len(s.corrections) < self._drift_frames:
            return False
        c = np.asarray(s.corrections)
        return bool(np.hypot(*(c[:, :2] - c[-1, :2]).T).max() <= LOCAL_RESET_SPREAD_M
                    and np.abs(wrap_angle(c[:, 2] - c[-1, 2])).max()
                    <= math.radians(LOCAL_RESET_SPREAD_DEG))

    @staticmethod
    def _still(s, x_then) -> bool:
        """Whether the estimate has not moved (STILL_M, STILL_DEG) since the last frame that
        fitted at the estimate, and the last frame judged was crowded (most of its points
        short of the walls: people round it, not a robot carried off, whose returns lie
        through the walls)."""
        if not s.fit_pose or not s.crowded:
            return False
        x, y, theta = s.fit_pose
        return (math.hypot(float(x_then[0]) - x, float(x_then[1]) - y) < STILL_M
                and abs(wrap_angle(float(x_then[2]) - theta)) < math.radians(STILL_DEG))

    def _count(self, s, fits: bool, x_then, *, at_estimate: bool) -> None:
        if at_estimate:
            s.fit_pose = tuple(float(v) for v in x_then[:3])
        if fits:
            s.bad_frames = 0
            s.good_in_a_row += 1
        else:
            if not self._still(s, x_then):      # (standing: the world changed, not the pose)
                s.bad_frames += 1
            s.good_in_a_row = 0

    def _check_lost(self, s, now, x_then) -> None:
        p = self.params
        if s.refused_in_a_row == 0 and s.good_in_a_row >= p.lost_frames:
            s.reset_locally = False
        # (the EKF's refusals say it is lost only where the frame does not fit at the
        # estimate either: where it does, the matches refused were the matcher fooled — for
        # REFUSED_LOST times as long at most: an estimate a little off can fit too; and a
        # robot standing still among people is not lost by frames they crowd: STILL_M)
        refused = s.refused_in_a_row >= p.lost_frames and not s.fits_at_estimate
        if refused or ((s.bad_frames >= p.lost_frames
                        or s.refused_in_a_row >= REFUSED_LOST * p.lost_frames)
                       and not self._still(s, x_then)):
            self._begin_search(s, LOST, now, x_then[:3])

    def _check_start(self, s, points, directions, pose, t_frame, now) -> None:
        """Told where it starts: once the first START_CHECK_S of frames are in, the best pose of
        the whole map for them (the global matcher) is compared with the pose told. Where the
        map explains them decisively better elsewhere (global_odds), the map's frame is not the
        world's, or the start is not where the robot stands: the localizer says it is lost
        (and is not driven on: :func:`~mssr_drake.diagram.termination_monitor`)."""
        p = self.params
        s.memory = np.vstack([s.memory, _memory_rows(pose, points, directions, t_frame)])
        if t_frame - s.memory[0, 2] < START_CHECK_S:
            freeze(s.memory)
            return
        pts, rays = self._memory_in_robot_frame(s, pose)
        s.memory = np.zeros((0, 5))
        freeze(s.memory)
        s.start_checked = True
        told = lm.match_window(self.field, pts, pose, half_width=p.window_max,
                               half_angle=math.radians(p.window_angle_max_deg),
                               rays=rays).best()[1]
        # The map's best pose for them more than 1 m (in x or y) or 20° from the pose told,
        # where it explains them decisively better (global_odds): searched for with the bound
        # at that score, so that a start that is where it was told prunes nearly all the map.
        elsewhere = lm.better_elsewhere(
            self.search, pts, pose, exclude=1.0, exclude_angle=math.radians(20.0), rays=rays,
            min_score=told + p.scan_correlation * math.log(p.global_odds))
        if elsewhere is not None:
            s.start_mismatch = True
            self._begin_search(s, LOST, now, pose)

    def match_near(self, points, directions, prior, P) -> PoseMeasurement:
        """The frame matched round ``prior`` (its covariance ``P`` sizing the window): the
        refined pose, its covariance and range-bias sensitivity, its score."""
        p = self.params
        sigma = np.sqrt(np.maximum(np.diag(P), 0.0))
        half = float(np.clip(3 * max(sigma[0], sigma[1]), p.window_min, p.window_max))
        angle = float(np.clip(3 * sigma[2], math.radians(p.window_angle_min_deg),
                              math.radians(p.window_angle_max_deg)))
        surface = lm.match_window(self.field, points, prior, half_width=half, half_angle=angle,
                                  rays=directions)
        best, _ = surface.best()
        refined = lm.refine(self.field, points, directions, best, sigma=p.match_sigma)
        _, surface_cov = lm.surface_covariance(surface, p.scan_correlation)
        step = surface.thetas[1] - surface.thetas[0] if len(surface.thetas) > 1 else 0.0
        window = (half, half, angle)
        cov = lm.match_covariance(refined, surface_cov, correlation=p.match_variance_scale,
                                  noise_floor=self.noise_floor, window=window,
                                  floor=(p.match_floor_position, p.match_floor_position,
                                         math.radians(p.match_floor_heading_deg)))
        # A second mode of the window (the scan fits another pose too) leaves the directions
        # to it unmeasured; one that lies only along the match's flat directions (a
        # corridor's axis, its doors alike) is none: those are not measured anyway.
        ambiguous = lm.ambiguous_directions(surface, p.scan_correlation,
                                            exclude=2.5 * surface.step, exclude_angle=2.5 * step,
                                            flat=lm.unconstrained_directions(cov))
        if ambiguous.size:
            cov = cov + lm.UNCONSTRAINED * (ambiguous @ ambiguous.T)
        pose = refined.pose.copy()
        return PoseMeasurement(pose=pose, covariance=cov,
                               range_bias_sensitivity=lm.measured_only(refined.bias_sensitivity,
                                                                       cov),
                               score=refined.inliers / max(refined.points, 1),
                               points=refined.points)

    # --- the search

    def _begin_search(self, s, mode, now, pose):
        """From tracking to searching the map (``mode``: GLOBAL or LOST): a uniform prior over
        the free space."""
        p = self.params
        s.losses += mode == LOST and s.mode != LOST
        s.fit_pose = ()
        self._set_mode(s, mode, now)
        s.particles = pf.sample_free_poses(self.field.free, self.field.origin,
                                           self.field.resolution, p.max_particles, s.rng)
        s.weights = np.full(len(s.particles), 1.0 / len(s.particles))
        s.w_slow = s.w_fast = 0.0
        s.last_pose = None
        s.memory = np.zeros((0, 5))
        s.last_global_search = -math.inf
        s.bad_frames = s.refused_in_a_row = s.good_in_a_row = 0
        s.corrections = ()
        freeze(s.particles, s.weights, s.memory)

    def _search(self, s, scan, points, directions, x_then, now):
        p = self.params
        pose = x_then[:3]
        rng = s.rng
        if s.mode != TRACKING and not len(s.particles):
            self._begin_search(s, s.mode, now, pose)
        # Predict: the estimate's motion since the last frame (odometry, and the compass where
        # the EKF has one), in the robot's frame then.
        particles = s.particles
        if s.last_pose is not None:
            delta = _relative(s.last_pose, pose)
            if abs(delta[0]) + abs(delta[1]) + abs(delta[2]) > 1e-9:
                particles = pf.motion_update(particles, delta, p.odometry_alphas, rng)
        s.last_pose = pose.copy()
        # The frames of the last seconds, in the estimate's frame (for the global matcher).
        if len(points):
            s.memory = np.vstack([s.memory[s.memory[:, 2] >= now - p.search_memory],
                                  _memory_rows(pose, points, directions, now)])
        weights = s.weights
        if len(points) >= p.min_points:
            keep = lm.thin_points(len(points), p.particle_points)
            log_l = pf.log_weights(particles, points[keep], self.pf_table, self.field.origin,
                                   self.field.resolution, self.pf_low,
                                   rays=lm.unit_rays(directions[keep]),
                                   back_face=lm.BACK_FACE, packed=self.pf_packed)
            # augmented MCL: the mean likelihood per point, its slow and fast averages
            w_avg = math.exp(pf.mean_log_likelihood(log_l) / len(keep))
            s.w_slow = w_avg if s.w_slow == 0 else s.w_slow + p.alpha_slow * (w_avg - s.w_slow)
            s.w_fast = w_avg if s.w_fast == 0 else s.w_fast + p.alpha_fast * (w_avg - s.w_fast)
            log_w = np.log(np.maximum(weights, 1e-300)) + log_l / p.scan_correlation
            weights = pf.normalized(log_w)
            particles, weights = self._resample(s, particles, weights, pose, now)
        s.particles, s.weights = particles, weights
        s.explore = explore_target(pose, s.memory[:, :2], radius=self.geometry.footprint_radius)
        freeze(s.particles, s.weights, s.memory, s.explore)
        self._decide(s, float(scan.time), pose, now, (points, directions))

    def _resample(self, s, particles, weights, pose, now):
        p = self.params
        rng = s.rng
        n_eff = 1.0 / float(np.sum(weights * weights))
        if n_eff < 0.5 * len(particles):
            particles = pf.kld_resample(particles, weights, rng, min_particles=p.min_particles,
                                        max_particles=p.max_particles, epsilon=p.kld_epsilon,
                                        z=p.kld_z)
            # augmented MCL: poses drawn anew over the free space where the fast average has
            # fallen below the slow (the filter's poses explain the frames less than they did)
            inject = max(0.0, 1.0 - s.w_fast / s.w_slow) if s.w_slow > 0 else 0.0
            n_new = int(rng.binomial(len(particles), min(inject, 1.0)))
            if n_new:
                particles = particles.copy()
                particles[rng.choice(len(particles), n_new, replace=False)] = \
                    pf.sample_free_poses(self.field.free, self.field.origin,
                                         self.field.resolution, n_new, rng)
            weights = np.full(len(particles), 1.0 / len(particles))
        # The global matcher: the poses that fit the last seconds' frames best, injected
        # (sensor resetting): the filter need not wait for a particle to fall near the truth.
        if now - s.last_global_search >= p.global_search_period \
                and len(s.memory) >= 2 * p.min_points:
            s.last_global_search = now
            found = self._global_match(s, pose)
            if found is not None:
                seeds = [found.pose] + ([found.second_pose]
                                        if np.all(np.isfinite(found.second_pose)) else [])
                n_each = max(p.min_particles // 2, len(particles) // 10)
                extra = np.vstack([np.asarray(q)[None] + rng.normal(
                    0.0, [0.1, 0.1, math.radians(3.0)], (n_each, 3)) for q in seeds])
                n = len(particles)
                particles = np.vstack([particles, extra])
                # each injected pose weighs as much as a particle does on average
                weights = np.concatenate([weights, np.full(len(extra), 1.0 / n)])
                weights = weights / weights.sum()
        return particles, weights

    def _memory_in_robot_frame(self, s, pose):
        """The remembered frames' points and their beams' directions in the robot's frame now
        (thinned)."""
        keep = lm.thin_points(len(s.memory), 4 * self.params.max_points)
        pts = _relative_points(pose, s.memory[keep, :2])
        c, sn = math.cos(pose[2]), math.sin(pose[2])
        rays = s.memory[keep, 3:5]
        return pts, np.column_stack([c * rays[:, 0] + sn * rays[:, 1],
                                     -sn * rays[:, 0] + c * rays[:, 1]])

    def _global_match(self, s, pose):
        pts, rays = self._memory_in_robot_frame(s, pose)
        if len(pts) < 2 * self.params.min_points:
            return None
        return lm.match_global(self.search, pts, rays=rays)

    def _decide(self, s, t_frame, pose, now, frame):
        """The search's verdict: one mode that the matcher confirms and no other place of the
        map explains as well — localized (the EKF is set there); several modes — ambiguous;
        none yet — global (or lost)."""
        p = self.params
        found = pf.clusters(s.particles, s.weights)
        s.modes = len(found)
        s.best_weight = found[0].weight if found else math.nan
        searching = GLOBAL if s.mode == GLOBAL or (s.mode == AMBIGUOUS and s.losses == 0) else LOST
        if not found:
            self._set_mode(s, searching, now)
            return
        top = found[0]
        spread_ok = (math.sqrt(max(top.covariance[0, 0], top.covariance[1, 1]))
                     <= p.converged_position_std and math.sqrt(top.covariance[2, 2])
                     <= math.radians(p.converged_heading_std_deg))
        several = len(found) > 1 and found[1].weight >= 0.05
        if top.weight >= p.converged_weight and spread_ok:
            verdict = self._confirm(s, top, pose, t_frame, now, frame)
            if verdict in ("localized", "wait"):
                return                           # (waiting: the state it had)
            self._set_mode(s, AMBIGUOUS if verdict == "ambiguous" else searching, now)
            return
        self._set_mode(s, AMBIGUOUS if several else searching, now)

    def _confirm(self, s, top: pf.Cluster, pose, t_frame, now, frame) -> str:
        """The filter's mode checked on the last seconds' frames: matched round it, and against
        the best pose of the map elsewhere (the global matcher's second mode)."""
        p = self.params
        pts, rays = self._memory_in_robot_frame(s, pose)
        # (evidence first: the frames of CONFIRM_AFTER_S at least, a turn's part, not one frame)
        if len(pts) < 2 * p.min_points or now - s.last_confirm < p.global_search_period \
                or not len(s.memory) or s.memory[-1, 2] - s.memory[0, 2] < CONFIRM_AFTER_S:
            return "wait"
        s.last_confirm = now
        cov = np.diag([0.3 ** 2, 0.3 ** 2, math.radians(5.0) ** 2])
        # (the beams' directions, for which face of a wall each point is on; the remembered
        # match's range-bias sensitivity is not used)
        match = self.match_near(pts, rays, top.mean, cov)
        if match.score < p.accept_fraction:
            return "wait"
        found = lm.match_global(self.search, pts, rays=rays)
        if not np.isfinite(found.score):
            return "wait"
        near_first = (math.hypot(found.pose[0] - match.pose[0], found.pose[1] - match.pose[1])
                      < 1.0 and abs(_wrap(found.pose[2] - match.pose[2])) < math.radians(30))
        if not near_first:
            # the best place on the map is not the filter's: the filter has not found it yet
            return "ambiguous"
        odds = (found.score - found.second_score) / p.scan_correlation
        if odds < math.log(p.global_odds):
            return "ambiguous"
        # Localized: the pose at the frame's time (the remembered points are in the robot's
        # frame then). The remembered frames were placed by the estimate as it dead-reckoned
        # (a compass's ±0.5° smears them by centimetres): the pose is refined on this frame
        # alone, whose points are the robot's own.
        # It must be constrained in every direction: a pose the frame leaves free along a
        # corridor's axis, or a room's whose far end is beyond the laser, is no pose to track
        # from — the robot turns on, and a later frame sees more.
        bound = dict(position=RELOCALIZED_BOUND[0], heading=math.radians(RELOCALIZED_BOUND[1]))
        points, directions = frame
        if len(points) < p.min_points:
            return "wait"
        keep = lm.thin_points(len(points), p.max_points)
        found = self.match_near(points[keep], directions[keep], match.pose,
                                np.diag([0.2 ** 2, 0.2 ** 2, math.radians(4.0) ** 2]))
        if found.score < p.accept_fraction or not lm.constrained(found.covariance, **bound):
            return "wait"
        cov = found.covariance
        s.relocalization = PoseMeasurement(
            seq=s.relocalization.seq + 1, time=t_frame, pose=found.pose, covariance=cov,
            range_bias_sensitivity=found.range_bias_sensitivity, score=found.score,
            points=found.points)
        s.particles = np.zeros((0, 5))
        s.weights = np.zeros(0)
        s.memory = np.zeros((0, 5))
        s.explore = np.full(2, np.nan)
        freeze(s.particles, s.weights, s.memory, s.explore)
        s.bad_frames = s.refused_in_a_row = 0
        s.corrections = ()
        self._set_mode(s, TRACKING, now)
        return "localized"

    def _set_mode(self, s, mode, now):
        if mode != s.mode:
            s.mode = mode
            s.transitions = s.transitions + ((now, mode),)


def explore_target(pose, points_world, *, radius: float, reach: float = 2.5,
                   directions: int = 36) -> np.ndarray:
    """Where the robot may move to see more: up to ``reach`` [m] along the direction whose way
    is clearest of the ``points_world`` (a body of ``radius`` keeping clear of them by 0.1 m),
    in the points' frame; NaN where no direction has 0.5 m of room."""
    if not len(points_world):
        return np.full(2, np.nan)
    rel = np.asarray(points_world, float)[:, :2] - np.asarray(pose[:2], float)
    angles = pose[2] + np.linspace(0.0, 2 * math.pi, directions, endpoint=False)
    d = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    along = rel @ d.T                                   # (n, directions)
    across = np.abs(rel[:, :1] * d[None, :, 1] - rel[:, 1:] * d[None, :, 0])
    blocking = (along > 0) & (across < radius + 0.1)
    free = np.where(blocking, along, np.inf).min(axis=0) - radius - 0.1
    room = np.minimum(free, reach)
    best = int(np.argmax(room))
    if room[best] < 0.5:
        return np.full(2, np.nan)
    return np.asarray(pose[:2], float) + room[best] * d[best]


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


def _relative(a, b) -> np.ndarray:
    """Pose ``b`` in the frame of pose ``a`` (dx, dy, dθ)."""
    c, s = math.cos(a[2]), math.sin(a[2])
    dx, dy = b[0] - a[0], b[1] - a[1]
    return np.array([c * dx + s * dy, -s * dx + c * dy, _wrap(b[2] - a[2])])


def _memory_rows(pose, points, directions, t) -> np.ndarray:
    """A frame's remembered rows (x, y, t, ux, uy): its points and their beams' unit directions
    in the estimate's frame, at the pose the estimate had."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    rays = lm.unit_rays(directions)
    return np.column_stack([pose[0] + c * points[:, 0] - s * points[:, 1],
                            pose[1] + s * points[:, 0] + c * points[:, 1],
                            np.full(len(points), t),
                            c * rays[:, 0] - s * rays[:, 1], s * rays[:, 0] + c * rays[:, 1]])


def _relative_points(pose, world) -> np.ndarray:
    c, s = math.cos(pose[2]), math.sin(pose[2])
    dx, dy = world[:, 0] - pose[0], world[:, 1] - pose[1]
    return np.column_stack([c * dx + s * dy, -s * dx + c * dy])
