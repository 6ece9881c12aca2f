"""The EKF of §3 as a LeafSystem: odometry predicts, compass / laser landmarks / camera correct.

The math is :mod:`mssr_drake.systems.navigation.ekf_math`; this system holds the estimate and
its covariance in state, predicts at the encoders' rate with the measured
wheel speeds, and applies each correction once, when a sensor's sequence
number says it is new.
"""

import dataclasses as dc
import math
from typing import NamedTuple

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import BasicVector, LeafSystem

from mssr_drake.copying import copy_value, freeze
from mssr_drake.messages import Measurement, PoseMeasurement
from mssr_drake.numeric import FLOAT, interpolate_poses
from mssr_drake.scenario import EkfParams, RobotParams
from mssr_drake.systems.navigation import ekf_math
from mssr_drake.systems.ports import eval_optional

SENSORS = ("compass", "laser_landmarks", "camera", "map_match")


class CorrectionCounts(NamedTuple):
    """What became of one sensor's readings: ``accepted`` (corrections made),
    ``rejected`` (outside the χ² gate, or no landmark to associate), ``invalid`` (not
    finite, malformed, or naming no landmark), ``skipped`` (readings that came and went
    between two updates — the sensor faster than the filter — or the same view again).
    Immutable (so the state's copies share it): :meth:`added` makes the next one."""

    accepted: int = 0
    rejected: int = 0
    invalid: int = 0
    skipped: int = 0

    def added(self, *, accepted=0, rejected=0, invalid=0, skipped=0) -> "CorrectionCounts":
        return CorrectionCounts(self.accepted + accepted, self.rejected + rejected,
                                self.invalid + invalid, self.skipped + skipped)


@dc.dataclass
class EkfState:
    """The filter's state: the (augmented) estimate x and its covariance P, the time it is
    of, each sensor's counters, and the odometry it dead-reckons beside it."""

    x: np.ndarray
    P: np.ndarray
    time_valid: float = 0.0
    last_seq: dict = dc.field(default_factory=lambda: {s: -1 for s in SENSORS})
    counts: dict = dc.field(default_factory=lambda: {s: CorrectionCounts() for s in SENSORS})
    # odometry samples refused as not finite, or as faster than the wheels can turn (the
    # pose then coasts, its covariance grows)
    odometry_invalid: int = 0
    # where each sensor's readings were last used (see min_motion_between_corrections)
    last_used_at: dict = dc.field(default_factory=dict)
    last_nis: dict = dc.field(default_factory=lambda: {s: math.nan for s in SENSORS})
    nis_sum: dict = dc.field(default_factory=lambda: {s: 0.0 for s in SENSORS})
    # The odometry alone, dead-reckoned (x, y, θ), now and as (time_valid, pose) over the
    # last HISTORY_S: a measurement taken in the past is predicted from the current
    # estimate moved back by the odometry's motion since (out-of-sequence measurements).
    odometry: np.ndarray = dc.field(default_factory=lambda: np.zeros(3))
    # rows (time_valid, x, y, θ), oldest first (one array: Drake copies the state often)
    history: np.ndarray = dc.field(default_factory=lambda: np.zeros((0, 4)))
    # Per history row, the process noise w since its time and its covariance with the
    # estimate's error: (C = cov(e, w), cov(w)) (ekf_math.lag_predict), so that a
    # measurement of that time is fused as one of the past (ekf_math.delayed_gated_update).
    lag: np.ndarray = dc.field(default_factory=lambda: np.zeros(
        (0, 2, ekf_math.STATE_SIZE, ekf_math.STATE_SIZE)))
    # each laser landmark's bearing from the LRF when it was last used [rad]
    landmark_bearings: dict = dc.field(default_factory=dict)
    # The last wheel speeds (ω_R, ω_L) and the wheels (R, L), to carry the odometry on
    # to a measurement taken after the time the estimate is of.
    wheel_speeds: tuple = (0.0, 0.0)
    wheels: tuple | None = None        # (wheel radius, wheel base) [m]
    # The localizer's relocalizations taken (the last one's seq, and its time: a map match of
    # a frame before it is of the pose the estimate no longer holds)
    relocalizations: int = 0
    last_reset_seq: int = -1
    reset_time: float = -math.inf
    matches_since_reset: int = 0

    def __deepcopy__(self, memo):
        # Drake copies the filter's state twice per update: field by field, by hand (the
        # arrays are frozen or copied by copy_value; the counters' containers anew).
        new = object.__new__(EkfState)
        d = self.__dict__
        new.__dict__.update(d)
        for name in ("x", "P", "odometry", "history", "lag"):
            new.__dict__[name] = copy_value(d[name])
        new.last_seq, new.last_nis, new.nis_sum = (dict(self.last_seq), dict(self.last_nis),
                                                   dict(self.nis_sum))
        new.landmark_bearings = dict(self.landmark_bearings)
        new.counts = dict(self.counts)            # (its counters are immutable)
        new.last_used_at = {k: copy_value(v) for k, v in self.last_used_at.items()}
        return new

    def odometry_at(self, t: float) -> np.ndarray:
        """The dead-reckoned pose at time ``t``: interpolated in the history, or carried on
        at the last wheel speeds after the estimate's time."""
        if t > self.time_valid and self.wheels is not None:
            return ekf_math.odometry_pose(self.odometry, self.x, *self.wheel_speeds,
                                          t - self.time_valid, *self.wheels)
        if not len(self.history) or t == self.time_valid:
            return self.odometry
        return interpolate_poses(t, np.append(self.history[:, 0], self.time_valid),
                                 np.vstack([self.history[:, 1:4], self.odometry]))

    def state_at(self, t: float):
        """The estimate of the state at time ``t``, and its Jacobian ∂x_t/∂x."""
        return ekf_math.pose_back(self.x, self.odometry, self.odometry_at(t))

    def prior_at(self, t: float):
        """What a measurement of time ``t`` is fused against: (x_t, ∂x_t/∂x, the lag terms at
        t); the estimate itself where ``t`` is not finite (a reading of no known time)."""
        if not math.isfinite(t):
            return self.x, np.eye(len(self.x)), np.zeros(self.lag.shape[1:])
        x_then, J = self.state_at(t)
        return x_then, J, self.lag_at(t)

    def lag_at(self, t: float) -> np.ndarray:
        """The lag terms (C, cov(w)) at time ``t`` (interpolated between the history's
        rows; zero now and after, and before the first row those of the first)."""
        if not t < self.time_valid or not len(self.lag):
            return np.zeros(self.lag.shape[1:])
        times = np.append(self.history[:, 0], self.time_valid)
        j = min(max(int(np.searchsorted(times, t)), 1), len(times) - 1)
        span = times[j] - times[j - 1]          # (0 at the start: two rows of t = 0)
        a = min(max((t - times[j - 1]) / span, 0.0), 1.0) if span > 0 else 1.0
        later = self.lag[j] if j < len(self.lag) else 0.0
        return (1 - a) * self.lag[j - 1] + a * later


#: After a relocalization the EKF takes this many map matches even at rest.
MATCHES_AFTER_RESET = 5
#: How long the EKF remembers its past estimates [s].
HISTORY_S = 0.5
#: The fastest wheel speed the EKF believes, as a multiple of the robot's limit (a margin
#: for the encoders' noise and the motors' overshoot).
PLAUSIBLE_WHEEL_SPEED = 1.5
#: How far the LMS's beams must have moved across a laser landmark (a multiple of the
#: post's radius a) before the filter uses it again. Where a beam meets the post fixes
#: the error of its centre, the same again from the same view; over a beam's lateral
#: offset u ~ U(−a, a) that error's correlation falls to zero at a shift of 0.4 a
#: (and goes negative beyond).
LANDMARK_SHIFT = 0.4


class Ekf(LeafSystem):
    """Extended Kalman filter over the pose (x, y, θ) (eq. 2–12), augmented with the
    run's systematic errors: the wheels' radius and wheel-base errors and the laser's
    range bias (the layout of :mod:`~mssr_drake.systems.navigation.ekf_math`).

    .. pydrake_system::

        name: Ekf
        input_ports:
        - wheel_speed_measured
        - heading (optional)
        - landmarks (optional)
        - bearings (optional)
        - map_match (optional)
        - relocalization (optional)
        output_ports:
        - pose_estimate
        - covariance
        - nis
        - state
        - systematic_errors
        - estimate_time

    - ``map_match``: the localizer's pose measurements on the known map
      (:class:`~mssr_drake.messages.PoseMeasurement`: each with its covariance, χ² gated
      with 3 degrees of freedom, evaluated at the frame's time); ``relocalization``: a pose
      the localizer found globally, which replaces the estimate's pose and its covariance.
    - ``pose_estimate``: x̂ = (x, y, θ); ``covariance``: the pose's P, row-major
      (9); ``nis``: the last NIS of (compass, laser landmarks, camera, map match), NaN
      before any; ``systematic_errors``: the estimated (e_R, e_L, e_b, b);
      ``estimate_time``: the time the estimate is of; ``state``:
      the whole :class:`EkfState` (the augmented x and P, counters included).

    The update runs half an encoder period after the encoders, so that it
    integrates the wheel speeds just measured; ``time_valid`` in the state is
    the time the estimate is of. ``landmark_radius`` (the reflector posts') sets
    how far the beams must move across a post before it is used again
    (:data:`LANDMARK_SHIFT`; 0: no such rule). A wheel speed that is not finite, or beyond
    :data:`PLAUSIBLE_WHEEL_SPEED` times the robot's ``max_wheel_speed`` (an increment no
    wheel makes in one period: a corrupted count), is refused and counted in
    ``odometry_invalid``; the pose then coasts with its covariance grown as if the wheels
    had turned at full speed.
    """

    def __init__(self, *, params: EkfParams, robot: RobotParams, period: float, x0,
                 reflectors=(), camera_landmarks=(), laser_offset=(0.0, 0.0),
                 camera_offset=(0.0, 0.0), landmark_radius=0.0, map_match: bool = False,
                 initial_std=None):
        LeafSystem.__init__(self)
        self.params, self.robot, self.period = params, robot, period
        self.landmark_radius = float(landmark_radius)
        self.reflectors = [np.asarray(m, float)[:2] for m in reflectors]
        self.camera_landmarks = [np.asarray(m, float)[:2] for m in camera_landmarks]
        self.laser_offset, self.camera_offset = tuple(laser_offset), tuple(camera_offset)
        self._wheels = self.DeclareVectorInputPort("wheel_speed_measured", 2)
        self._inputs = {
            "compass": self.DeclareAbstractInputPort("heading", Value(Measurement())),
            "laser_landmarks": self.DeclareAbstractInputPort("landmarks", Value(Measurement())),
            "camera": self.DeclareAbstractInputPort("bearings", Value(Measurement())),
        }
        self._map_match = self.DeclareAbstractInputPort("map_match", Value(PoseMeasurement()))
        self._relocalization = self.DeclareAbstractInputPort("relocalization",
                                                             Value(PoseMeasurement()))
        sp, se = params.initial_position_std, params.wheel_radius_error_std
        sh = math.radians(params.initial_heading_std_deg)
        if initial_std is not None:          # (a robot not told where it is: the map's size)
            sp, sh = initial_std
        P0 = np.diag([sp**2, sp**2, sh ** 2,
                      se**2, se**2, params.wheel_base_error_std**2,
                      params.laser_range_bias_std**2])
        x0 = np.concatenate([np.asarray(x0, float)[:3], np.zeros(ekf_math.STATE_SIZE - 3)])
        # The random walk only for the errors estimated (a zero prior trusts the nominal).
        self.error_walk = tuple((params.odometry_error_walk * (np.array(
            [se, se, params.wheel_base_error_std]) > 0)).tolist())
        initial = EkfState(x=x0, P=P0, odometry=x0[:3].copy(),
                           wheels=(robot.wheel_radius, robot.wheel_base))
        self._state = self.DeclareAbstractState(Value(initial))
        self.DeclareStateOutputPort("state", self._state)
        ticket = {self.abstract_state_ticket(self._state)}
        self.DeclareVectorOutputPort("pose_estimate", BasicVector(3), self._calc_pose,
                                     prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("covariance", BasicVector(9), self._calc_cov,
                                     prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("nis", BasicVector(len(SENSORS)), self._calc_nis,
                                     prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort(
            "estimate_time", BasicVector(1),
            lambda context, out: out.SetAtIndex(0, self._get(context).time_valid),
            prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort(
            "systematic_errors", BasicVector(ekf_math.STATE_SIZE - 3),
            lambda context, out: out.SetFromVector(self._get(context).x[3:]),
            prerequisites_of_calc=ticket)
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, period / 2, self._update)
        self.gates = {"compass": ekf_math.chi2_gate(params.gate_probability, 1),
                      "laser_landmarks": ekf_math.chi2_gate(params.gate_probability, 2),
                      "camera": ekf_math.chi2_gate(params.gate_probability, 1),
                      "map_match": ekf_math.chi2_gate(params.gate_probability, 3)}
        self.R = {"compass": np.array([[math.radians(params.compass_std_deg) ** 2]]),
                  "laser_landmarks": np.diag([params.landmark_range_std ** 2,
                                              math.radians(params.landmark_bearing_std_deg) ** 2]),
                  "camera": np.array([[math.radians(params.camera_bearing_std_deg) ** 2]])}
        self.enabled = {"compass": params.use_compass,
                        "laser_landmarks": params.use_laser_landmarks,
                        "camera": params.use_camera,
                        "map_match": bool(map_match and params.use_map_match)}
        self.relocalizable = bool(map_match)

    def _get(self, context) -> EkfState:
        return context.get_abstract_state(int(self._state)).get_value()

    def _calc_pose(self, context, out):
        out.SetFromVector(self._get(context).x[:3])

    def _calc_cov(self, context, out):
        out.SetFromVector(self._get(context).P[:3, :3].ravel())

    def _calc_nis(self, context, out):
        s = self._get(context)
        out.SetFromVector([s.last_nis[k] for k in SENSORS])

    def _update(self, context, state):
        # Drake hands the update a copy of the current state: it is changed in place.
        new = state.get_mutable_abstract_state(int(self._state)).get_mutable_value()
        now_valid = context.get_time() - self.period / 2
        history = new.history
        kept = np.searchsorted(history[:, 0], now_valid - HISTORY_S, side="right")
        new.history = np.concatenate((history[kept:],
                                      ((new.time_valid, *new.odometry.tolist()),)))
        new.lag = np.concatenate((new.lag[kept:], np.zeros((1, *new.lag.shape[1:]))))
        new.time_valid = now_valid
        # wheel_speeds is left at (0, 0) until a finite odometry sample sets it (without
        # odometry the estimate coasts, standing).
        new.wheel_speeds = (0.0, 0.0)
        # Python floats: scalar arithmetic on numpy scalars is several times slower
        omega_R, omega_L = self._wheels.Eval(context).tolist()
        fastest = PLAUSIBLE_WHEEL_SPEED * self.robot.max_wheel_speed
        if abs(omega_R) <= fastest and abs(omega_L) <= fastest:     # (False for NaN too)
            new.odometry = ekf_math.odometry_pose(
                new.odometry, new.x, omega_R, omega_L, self.period,
                self.robot.wheel_radius, self.robot.wheel_base)
            new.wheel_speeds = (omega_R, omega_L)
            self._predict(new, omega_R, omega_L, self.params.delta, self.params.q_floor)
        else:
            # No odometry (or none to believe): the pose stays, but it may have moved at up
            # to full speed.
            new.odometry_invalid += 1
            w = self.robot.max_wheel_speed
            self._predict(new, 0.0, 0.0, 0.0, w * w)
        if self.relocalizable:
            reset = eval_optional(self._relocalization, context)
            if reset is not None and reset.seq > new.last_reset_seq:
                self._relocalize(new, reset)
        if self.enabled["map_match"]:
            self._take_map_match(new, eval_optional(self._map_match, context))
        for sensor, port in self._inputs.items():
            m = eval_optional(port, context) if self.enabled[sensor] else None
            if m is None:
                continue
            if m.seq <= new.last_seq[sensor]:
                continue
            if new.last_seq[sensor] >= 0:
                new.counts[sensor] = new.counts[sensor].added(
                    skipped=m.seq - new.last_seq[sensor] - 1)
            new.last_seq[sensor] = m.seq
            times = m.row_times()
            if not len(m.values) == len(m.ids) == len(times):
                # a malformed reading: refused whole
                new.counts[sensor] = new.counts[sensor].added(invalid=len(m.values))
                continue
            if sensor != "compass" and len(m.values) and not self._moved_since(new, sensor):
                # the same view again: not used
                new.counts[sensor] = new.counts[sensor].added(skipped=len(m.values))
                continue
            if sensor != "compass" and len(m.values):
                new.last_used_at[sensor] = new.x.copy()
            stds = m.stds if m.stds is not None and len(m.stds) == len(m.values) \
                else (None,) * len(m.values)
            for row, ident, t_row, std in zip(m.values, m.ids, times, stds):
                self._correct(new, sensor, np.asarray(row, float), int(ident), float(t_row),
                              std)
        # Each update makes these anew, never changes them: frozen, Drake's copies of the
        # state share them.
        freeze(new.x, new.P, new.odometry, new.history, new.lag)

    def _predict(self, s: EkfState, omega_R, omega_L, delta, q_floor):
        """Eq. 5–7, and the lag terms carried on by the same step."""
        s.x, s.P, A, Q = ekf_math.predict_terms(
            s.x, s.P, omega_R, omega_L, self.period, R=self.robot.wheel_radius,
            L=self.robot.wheel_base, delta=delta, q_floor=q_floor, error_walk=self.error_walk)
        s.lag = ekf_math.lag_predict(s.lag, A, Q)

    def _relocalize(self, s: EkfState, m: PoseMeasurement) -> None:
        """The localizer's pose found globally (at ``m.time``), carried on to the estimate's
        time by the odometry, becomes the estimate's pose with the localizer's covariance; its
        correlations with the rest of the state are forgotten."""
        s.last_reset_seq = m.seq
        if not (np.all(np.isfinite(m.pose)) and np.all(np.isfinite(m.covariance))):
            return
        then = s.odometry_at(m.time) if math.isfinite(m.time) else s.odometry
        x = s.x.copy()
        P = s.P.copy()
        # The pose found holds the laser's range bias b times its sensitivity S (as a map
        # match does): the pose is z − S·b̂, uncertain by R + S P_bb Sᵀ, correlated with b̂.
        S = np.asarray(m.range_bias_sensitivity, float)
        pose, cov = np.asarray(m.pose, float), 0.5 * (m.covariance + m.covariance.T)
        P[:3, :] = 0.0
        P[:, :3] = 0.0
        if len(x) > ekf_math.RANGE_BIAS and np.all(np.isfinite(S)):
            b, Pbb = x[ekf_math.RANGE_BIAS], s.P[ekf_math.RANGE_BIAS, ekf_math.RANGE_BIAS]
            pose = pose - S * b
            cov = cov + Pbb * np.outer(S, S)
            P[:3, ekf_math.RANGE_BIAS] = P[ekf_math.RANGE_BIAS, :3] = -S * Pbb
        # carried on to now by the odometry, with the process noise since the pose's time
        lag = s.lag_at(m.time)                 # (zero for a pose of no known time)
        x[:3] = ekf_math.pose_forward(pose, then, s.odometry)
        P[:3, :3] = cov + lag[1][:3, :3]
        s.x, s.P = x, P
        if len(s.lag):
            # the pose's error is now the localizer's, uncorrelated with the noise before
            lag = s.lag.copy()
            lag[:, 0, :3, :] = 0.0
            s.lag = lag
        s.relocalizations += 1
        s.matches_since_reset = 0
        s.reset_time = m.time if math.isfinite(m.time) else s.time_valid
        s.last_used_at.pop("map_match", None)

    def _take_map_match(self, s: EkfState, m: PoseMeasurement | None) -> None:
        """A new map match, counted as the other sensors' readings are: used once the robot has
        moved since the last one used (the same view's errors repeat), or where it says much
        more than the estimate knows (at rest after a start or a relocalization)."""
        sensor = "map_match"
        if m is None or m.seq <= s.last_seq[sensor]:
            return
        if s.last_seq[sensor] >= 0:
            s.counts[sensor] = s.counts[sensor].added(skipped=m.seq - s.last_seq[sensor] - 1)
        s.last_seq[sensor] = m.seq
        if not m.time >= s.reset_time:
            s.counts[sensor] = s.counts[sensor].added(skipped=1)   # of the pose before a reset
            return
        if not (np.all(np.isfinite(m.pose)) and np.all(np.isfinite(m.covariance))
                and np.all(np.isfinite(m.range_bias_sensitivity))):
            s.counts[sensor] = s.counts[sensor].added(invalid=1)
            return
        if not self.wants_map_match(s, m.covariance):
            s.counts[sensor] = s.counts[sensor].added(skipped=1)
            return
        x_then, J, lag = s.prior_at(m.time)
        z_pred, H = ekf_math.pose_measurement(x_then, m.range_bias_sensitivity)
        s.x, s.P, value, ok, G = ekf_math.delayed_gated_update(
            s.x, s.P, np.asarray(m.pose, float), z_pred, H, J, lag,
            0.5 * (m.covariance + m.covariance.T), [2], self.gates[sensor])
        s.last_nis[sensor] = value
        if ok:
            s.counts[sensor] = s.counts[sensor].added(accepted=1)
            s.nis_sum[sensor] += value
            if len(s.lag) and math.isfinite(m.time):
                s.lag = ekf_math.lag_correct(s.lag, s.history[:, 0], m.time, lag, G)
            s.last_used_at[sensor] = s.x.copy()
            s.matches_since_reset += 1
        else:
            s.counts[sensor] = s.counts[sensor].added(rejected=1)

    def wants_map_match(self, s: EkfState, covariance) -> bool:
        """Whether a map match of ``covariance`` would be used now, in the state ``s`` (before
        its χ² gate): the robot has moved since the last one used (the same view's errors
        repeat), or the match says much more than the estimate knows, or few have been used
        since a relocalization (the pose set may be off by its covariance, and the robot may
        stand a while). The localizer asks it too, and matches only the frames it would."""
        P, m = s.P, covariance
        informative = (P[0, 0] + P[1, 1] > 4.0 * (m[0, 0] + m[1, 1])
                       or P[2, 2] > 4.0 * m[2, 2]
                       or s.matches_since_reset < MATCHES_AFTER_RESET)
        return informative or self._moved_since(s, "map_match")

    def _moved_since(self, s: EkfState, sensor: str) -> bool:
        last = s.last_used_at.get(sensor)
        if last is None:
            return True
        p = self.params
        distance, turn = ((p.min_motion_between_map_matches, p.min_turn_between_map_matches_deg)
                          if sensor == "map_match" else
                          (p.min_motion_between_corrections, p.min_turn_between_corrections_deg))
        return (math.hypot(s.x[0] - last[0], s.x[1] - last[1]) >= distance
                or abs(ekf_math.wrap(s.x[2] - last[2], FLOAT)) >= math.radians(turn))

    def _correct(self, s: EkfState, sensor: str, z, ident: int, t_measured: float, std=None):
        """One correction. The prediction h(x) is made from the estimate at the time the
        measurement was taken (the current one moved back by the odometry since), and
        H = ∂h/∂x_then · ∂x_then/∂x; the process noise since then is the lag terms'
        (:func:`~mssr_drake.systems.navigation.ekf_math.delayed_gated_update`). ``std``:
        the reading's own standard deviations, if its sensor gave them (R is then theirs)."""
        counts = s.counts
        if not np.all(np.isfinite(z)):
            counts[sensor] = counts[sensor].added(invalid=1)
            return
        Rm, gate = self.R[sensor], self.gates[sensor]
        if std is not None and len(std) == len(Rm) and np.all(std > 0):
            Rm = np.diag(np.square(std))
        x_then, J, lag = s.prior_at(t_measured)
        j = -1
        if sensor == "compass":
            z_pred, H = ekf_math.heading(x_then)
            angular = [0]
        elif sensor == "laser_landmarks":
            C, Q_then = lag
            j, z_pred, H, _ = ekf_math.associate(
                x_then, J @ (s.P - C - C.T + Q_then) @ J.T, z, self.reflectors,
                lambda x, m: ekf_math.range_bearing(x, m, self.laser_offset), Rm, [1], gate)
            if j < 0:
                counts[sensor] = counts[sensor].added(rejected=1)
                return
            last = s.landmark_bearings.get(j)
            if last is not None and z_pred[0] * abs(ekf_math.wrap(z_pred[1] - last, FLOAT)) \
                    < LANDMARK_SHIFT * self.landmark_radius:
                counts[sensor] = counts[sensor].added(skipped=1)   # the same view of it
                return
            angular = [1]
        else:
            if not 0 <= ident < len(self.camera_landmarks):
                counts[sensor] = counts[sensor].added(invalid=1)   # no such landmark
                return
            z_pred, H = ekf_math.bearing(x_then, self.camera_landmarks[ident], self.camera_offset)
            angular = [0]
            # The pinhole's bearing φ = atan(column / f): a pixel spans cos²φ / f [rad]
            # (R's figure is the image centre's).
            Rm = Rm * math.cos(float(z[0])) ** 4
        s.x, s.P, value, ok, G = ekf_math.delayed_gated_update(s.x, s.P, z, z_pred, H, J, lag,
                                                               Rm, angular, gate)
        s.last_nis[sensor] = value
        if ok:
            counts[sensor] = counts[sensor].added(accepted=1)
            s.nis_sum[sensor] += value
            if len(s.lag):
                s.lag = ekf_math.lag_correct(s.lag, s.history[:, 0], t_measured, lag, G)
            if j >= 0:
                s.landmark_bearings[j] = float(z_pred[1])
        else:
            counts[sensor] = counts[sensor].added(rejected=1)
