"""The global planner (§5; docs/paper.md, interpretations) as a LeafSystem: it plans on the
navigation map and feeds the Lyapunov controller its reference poses O₁, O₂, …

It waits for the map of the start's 3D scan, plans, feeds the controller one
reference pose after another, and replans when an obstacle the sensors see blocks
the rest of the path or when the potential field reports no progress; with no path
it stops the robot and says so. The math (inflation, A*, smoothing, the reference
poses) is :mod:`mssr_drake.systems.navigation.planner_math`; the state it publishes
is a :class:`~mssr_drake.messages.PlannerState`.
"""

import math

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import BasicVector, LeafSystem

from mssr_drake.copying import freeze
from mssr_drake.messages import (
    FAILED,
    FOLLOWING,
    REACHED,
    TRACKING,
    WAITING,
    ControllerStatus,
    FieldStatus,
    LocalizationStatus,
    Plan,
    PlannerState,
    PlannerStatus,
    SafetyStatus,
)
from mssr_drake.numeric import FLOAT, wrap_angle
from mssr_drake.systems.navigation.planner_math import (
    arc_key,
    blocking_radius,
    controller_arc,
    goal_field,
    merge_points,
    path_free_on_grid,
    plan_on_grid,
    points_near_path,
)
from mssr_drake.systems.ports import eval_optional

#: Waiting for a blocked way, the robot faces the way's first corner at least this far [m].
WAY_AHEAD = 0.5
#: A robot turning in place to face its first reference pose goes on to it within this.
TURNED = math.radians(20.0)
#: The stop zone holding the robot this long [s] (the reference still ahead of it, farther
#: than the waypoint tolerance) makes it turn in place to face the reference, or, facing it
#: already, replan: the controller's command ran into a wall, and would stay there.
STOP_RECOVERY_TIME = 2.0
#: Without a pose, the robot turns in place toward a heading this far ahead of its own (the
#: controller's alignment then turns it at about k_α times this, within its limit) [rad].
LOOK_STEP = math.radians(30.0)
#: Turned this far in place without the localizer finding a pose, the robot moves to see
#: more: to where the localizer's last frames show the most room (its ``explore`` target),
#: for at most EXPLORE_TIME [s], then turns again.
LOOK_TURN = 2.0 * math.pi
EXPLORE_TIME = 15.0
#: A robot that has waited GIVE_ROOM_AFTER [s] in all for a blocked way where it stands
#: (within STAND_RADIUS [m]) drives back GIVE_ROOM_M [m] along the way it came (turned to face
#: it first: the laser looks), once from each place it stands at, then plans again: who
#: blocks the way may be waiting for the robot to let them by (a walker in a door 0.7 m ahead
#: kept its distance from the robot, and the robot waited for the door to clear until its
#: patience ran out). The way is the robot's own last TRAIL_POINTS positions, TRAIL_STEP [m]
#: apart.
GIVE_ROOM_AFTER, GIVE_ROOM_M, STAND_RADIUS = 5.0, 1.0, 0.2
TRAIL_STEP, TRAIL_POINTS = 0.1, 30
#: A relocalization that moves the estimate farther than this [m] from where the robot stood
#: (within STAND_RADIUS of its last pose) drops the trail (and the room being given).
RELOCALIZED_JUMP = 0.5
#: With a localizer, a replan that finds no path makes the robot stand and try again for this
#: long [s] before the run fails.
NO_PATH_PATIENCE = 5.0


class GlobalPlanner(LeafSystem):
    """Plans on the navigation map and feeds the Lyapunov controller its reference poses.

    .. pydrake_system::

        name: GlobalPlanner
        input_ports:
        - navigation_map
        - pose
        - obstacles
        - field_status
        - controller_status
        - safety_status (optional)
        - localization_status (optional)
        output_ports:
        - reference_pose
        - plan
        - planner_status

    - ``navigation_map``: the projector's :class:`~mssr_drake.messages.OccupancyGrid`
      (abstract).
    - ``pose``: the pose estimate (x, y, θ).
    - ``obstacles``: the sensed obstacle points (n, 2) in the world (abstract).
    - ``field_status``: the potential field's :class:`~mssr_drake.messages.FieldStatus`
      (its ``local_minimum``: no progress).
    - ``controller_status``: the controller's :class:`~mssr_drake.messages.ControllerStatus`
      (its ``at_goal``).
    - ``safety_status``: the arbiter's :class:`~mssr_drake.messages.SafetyStatus` (its
      ``stop_zone``: held for ``stop_recovery_time`` short of the reference, the robot turns
      in place to face it, or replans if it faces it already).
    - ``localization_status``: the map localizer's
      :class:`~mssr_drake.messages.LocalizationStatus`, where there is one. The planner does
      not plan on a pose the localizer does not have: while it is not tracking, the robot turns
      in place (a full turn shows the laser all round), then moves to where the localizer
      sees the most room, and turns again; the plan waits (or, lost on the way, is dropped).
      A relocalization (the estimate set anew) makes a new plan from where the robot is: the
      obstacles sensed before it were placed at a pose it did not have.
    - ``reference_pose``: the current O_k for the controller; before a plan,
      and after a failure, the pose the robot stood at (it stays put).
    - ``plan``: the :class:`~mssr_drake.messages.PlannerState` (path, waypoints, status,
      replans).
    - ``planner_status``: a :class:`~mssr_drake.messages.PlannerStatus` vector (status
      code, replans, reference index, path length).

    Until ``plan_time`` (when the start's 3D scan is in the map) the reference
    is the start position turned to face the goal (``face_goal``: the scan
    covers the half-space ahead, so it looks where the robot will go). It then
    plans, moves to the next reference pose within ``waypoint_tolerance``, and
    replans (at most every ``replan_period``) when a sensed obstacle comes
    within ``block_distance`` of the rest of the path, when the map changed
    under it, or on a local minimum; the obstacles sensed are remembered for the
    plans after. More than ``max_stalls`` local minima before the next reference
    pose is reached is a failure (no progress), as is no path. At a corner whose next reference
    pose lies more than ``corner_turn`` [rad] off the robot's heading (π: never), and at a new
    plan's first pose as far off, the robot turns in place to face it first. Given the
    ``controller``'s
    and the ``robot``'s parameters, a goal whose heading the controller's arc could not
    reach clear of the walls is driven to along the path and turned onto in place.
    """

    def __init__(self, *, goal_pose, period: float, plan_time: float, robot_radius: float,
                 margin: float, waypoint_tolerance: float, replan_period: float,
                 unknown_is_free: bool = True, block_distance: float | None = None,
                 face_goal: bool = True, recent_memory: float = 10.0, max_stalls: int = 5,
                 lethal_radius: float | None = None, controller=None, robot=None,
                 stop_recovery_time: float = STOP_RECOVERY_TIME, patience: float = 0.0,
                 corner_turn: float = math.pi, static_grid=None):
        LeafSystem.__init__(self)
        # the map's static layer (a building's known map), whose cost to the goal bounds the
        # search's (planner_math.goal_field; made at the first plan)
        self.static_grid, self._goal_field = static_grid, None
        self.corner_turn = float(corner_turn)
        self.patience = float(patience)
        self.controller, self.robot = controller, robot
        self.stop_recovery_time = stop_recovery_time
        self.lethal_radius = lethal_radius
        self.blocking_radius = blocking_radius(robot_radius, lethal_radius)
        self.goal = np.asarray(goal_pose, float)
        self.block_distance = robot_radius if block_distance is None else block_distance
        self.face_goal = face_goal
        self.recent_memory = recent_memory
        self.max_stalls = max_stalls
        self.plan_time, self.robot_radius, self.margin = plan_time, robot_radius, margin
        self.tolerance, self.replan_period = waypoint_tolerance, replan_period
        self.unknown_is_free = unknown_is_free
        self._arcs = {}          # the controller's arc from the last corner of the plan seen last
        self._map = self.DeclareAbstractInputPort("navigation_map", Value(object()))
        self._pose = self.DeclareVectorInputPort("pose", 3)
        self._obstacles = self.DeclareAbstractInputPort("obstacles", Value(np.zeros((0, 2))))
        self._field_status = self.DeclareVectorInputPort("field_status",
                                                         len(FieldStatus._fields))
        self._controller_status = self.DeclareVectorInputPort("controller_status",
                                                              len(ControllerStatus._fields))
        self._safety_status = self.DeclareVectorInputPort("safety_status",
                                                          len(SafetyStatus._fields))
        self._localization = self.DeclareVectorInputPort("localization_status",
                                                         len(LocalizationStatus._fields))
        self._state = self.DeclareAbstractState(Value(PlannerState()))
        ticket = {self.abstract_state_ticket(self._state)}
        self.DeclareVectorOutputPort("reference_pose", BasicVector(3), self._calc_reference,
                                     prerequisites_of_calc={self.abstract_state_ticket(
                                         self._state), self._pose.ticket()})
        self.DeclareStateOutputPort("plan", self._state)
        self.DeclareVectorOutputPort("planner_status", BasicVector(len(PlannerStatus._fields)),
                                     self._calc_status,
                                     prerequisites_of_calc=ticket)
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._update)

    def _get(self, context) -> PlannerState:
        return context.get_abstract_state(int(self._state)).get_value()

    def _calc_reference(self, context, out):
        s = self._get(context)
        reference = s.reference
        if s.turning or not math.isfinite(reference.sum()):
            # (turning in place: where the robot is now, facing the bearing — it may have
            # moved since, backing out of a tight spot, and must not drive back to where it was)
            pose = self._pose.Eval(context)
            reference = pose if not s.turning else np.array([pose[0], pose[1], reference[2]])
        out.SetFromVector(reference)

    def _calc_status(self, context, out):
        s = self._get(context)
        out.SetFromVector(PlannerStatus(code=s.status, replans=s.replans,
                                        reference_index=s.index, path_length=s.plan.length))

    def _first_reference(self, s: PlannerState, pose) -> np.ndarray:
        """A new plan's first reference: its first pose, or, where that lies behind the
        robot (beyond ±90° of its heading, farther than the waypoint tolerance) — or more than
        ``corner_turn`` off it, as at a corner — the robot's own position facing it
        (``s.turning``): the controller would back into it, and nothing senses behind the
        robot."""
        w = s.plan.waypoints[0]
        bearing = self._bearing_to_face(w, pose, min(math.pi / 2, self.corner_turn))
        s.turning = bearing is not None
        return np.array([pose[0], pose[1], bearing]) if s.turning else w.copy()

    def _bearing_to_face(self, w, pose, angle: float) -> float | None:
        """The bearing of the reference pose ``w`` from the robot where it lies farther than
        the waypoint tolerance and more than ``angle`` off the robot's heading (the robot
        turns in place to face it first); None where it does not."""
        bearing = math.atan2(w[1] - pose[1], w[0] - pose[0])
        if math.hypot(w[0] - pose[0], w[1] - pose[1]) > self.tolerance \
                and abs(wrap_angle(bearing - pose[2], FLOAT)) > angle:
            return bearing
        return None

    def _turn_at_corner(self, s: PlannerState, pose) -> None:
        """At a corner, the next reference pose more than ``corner_turn`` off the robot's
        heading (and farther than the waypoint tolerance): the robot turns in place to face
        it first (``s.turning``), where the controller would sweep it round on an arc — the
        laser looks along the next leg before the body moves across it (nothing senses behind
        the robot: an arc into a side door met a walker overtaking on that side)."""
        bearing = self._bearing_to_face(s.reference, pose, self.corner_turn)
        if bearing is not None:
            s.turning = True
            s.reference = np.array([pose[0], pose[1], bearing])
            s.message = "turning in place at a corner to face the next leg"

    def _plan(self, grid, obstacles, pose, expect_blocked: bool = False) -> Plan | None:
        if self.static_grid is not None and self._goal_field is None:
            # (made once, at the first plan: the goal and the static map do not change)
            self._goal_field = goal_field(self.static_grid, self.goal,
                                          robot_radius=self.robot_radius, margin=self.margin,
                                          lethal_radius=self.lethal_radius) or False
        arcs = {}
        plan = plan_on_grid(grid, obstacles, pose[:2], self.goal, robot_radius=self.robot_radius,
                            lethal_radius=self.lethal_radius,
                            margin=self.margin, unknown_is_free=self.unknown_is_free,
                            clear_start_radius=self.robot_radius + self.margin,
                            controller=self.controller, robot=self.robot,
                            expect_blocked=expect_blocked, field=self._goal_field or None,
                            arcs=arcs)
        if plan is not None and arcs:
            self._arcs = arcs      # (the arc it checked from its last corner: _driven_path's)
        return plan

    def _held_by_stop_zone(self, s: PlannerState, context, pose, now) -> str | None:
        """The stop zone's recovery. Held for ``stop_recovery_time`` with the reference
        farther than the waypoint tolerance, the robot turns in place to face it (``s.turning``);
        held facing it already, the reason to replan is returned (None otherwise). Giving
        room, standing for a person (the arbiter's ``give_way``: giving way, or the social
        distance) holds it as well — people stood in the way back too (a robot stood 15 s
        facing back, the way it meant to go behind it, where its laser could not see it
        clear again)."""
        safety = eval_optional(self._safety_status, context)
        offset = s.reference[:2] - pose[:2]
        status = None if safety is None else SafetyStatus(*safety.tolist())
        if status is None or not (status.stop_zone > 0.5 or (
                s.giving_room and status.give_way > 0.5)) \
                or math.hypot(*offset) <= self.tolerance:
            s.stopped_since = math.nan
            return None
        if not math.isfinite(s.stopped_since):
            s.stopped_since = now
        if now - s.stopped_since < self.stop_recovery_time:
            return None
        s.stopped_since = math.nan
        bearing = math.atan2(offset[1], offset[0])
        if abs(wrap_angle(bearing - pose[2], FLOAT)) > TURNED:
            s.turning = True
            s.reference = np.array([pose[0], pose[1], bearing])
            s.message = "turning to face the reference pose: the stop zone held the robot"
            return None
        return ("people held the robot on its way back" if status.stop_zone < 0.5
                else "the stop zone held the robot facing its reference pose")

    def _reason_to_replan(self, s: PlannerState, context, grid, pose, sensed) -> str | None:
        """Why the plan being followed needs replacing (None: it does not): a sensed obstacle
        on the rest of the path, a local minimum of the potential field (more than
        ``max_stalls`` of them fail the run instead), or the map changed under the path."""
        rest = s.remaining_path(pose)
        if points_near_path(rest, sensed, self.block_distance):
            return "an obstacle sensed on the path"
        safety = eval_optional(self._safety_status, context)
        giving_way = safety is not None and SafetyStatus(*safety.tolist()).give_way > 0.5
        if FieldStatus(*self._field_status.Eval(context)).local_minimum > 0.5 \
                and not giving_way:            # (standing for a person is no local minimum)
            s.stalls += 1
            if s.stalls > self.max_stalls:
                s.status, s.reference = FAILED, pose.copy()
                s.message = (f"no progress to the goal after {self.max_stalls} replans "
                             "(a local minimum of the potential field)")
                return None
            return "no progress (a local minimum of the potential field)"
        occupied = grid.occupied_count()
        if occupied != s.map_occupied:
            s.map_occupied = occupied
            if not path_free_on_grid(grid, self._driven_path(s, pose),
                                     robot_radius=self.blocking_radius):
                return "the map changed under the path"
        return None

    def _driven_path(self, s: PlannerState, pose) -> np.ndarray:
        """The rest of the path as the robot will drive it: the corners, and onto a goal
        reached on the controller's own arc (no approach pose before it), that arc — from the
        robot where it is on the last leg, else from the last corner headed along the leg.
        (The walls beside the arc may have been unknown when the plan judged it clear.)"""
        rest = s.remaining_path(pose)
        waypoints = s.plan.waypoints
        approached = len(waypoints) >= 2 and np.allclose(waypoints[-2, :2], waypoints[-1, :2])
        if self.controller is None or self.robot is None or approached or len(rest) < 2:
            return rest
        if len(rest) == 2:
            start = pose
        else:
            d = rest[-1] - rest[-2]
            start = (*rest[-2], math.atan2(d[1], d[0]))
        key = arc_key(start, waypoints[-1], s.plan.length)
        arc = self._arcs.get(key)
        if arc is None:         # (from a corner the arc is the plan's own: made once per plan)
            arc = controller_arc(start, waypoints[-1], self.controller, self.robot,
                                 s.plan.length)
            if len(rest) > 2:
                self._arcs = {key: arc}
        return np.vstack([rest[:-1], arc])

    def _replan(self, s: PlannerState, grid, pose, now, why: str, sensed,
                patient: bool = False) -> None:
        """A new plan round everything sensed; failing that, round what was sensed in the
        last ``recent_memory`` seconds (older points may be misplaced, or gone); failing
        that, round what the sensors see now. No path even then is a failure."""
        s.replans += 1
        s.last_replan = now
        recent = s.memory[s.memory[:, 2] >= now - self.recent_memory, :2]
        # (a way in question — what the robot sensed or waits for may block every way: each
        # try asks first whether there is one at all, cheaply, rather than search all the
        # robot's side of the building to find none)
        for points, how in ((s.memory[:, :2], ""), (recent, ", round the recent obstacles only"),
                            (sensed, ", round the obstacles in view only")):
            plan = self._plan(grid, points, pose, expect_blocked=True)
            if plan is not None:
                break
        if plan is None:
            wait = max(NO_PATH_PATIENCE if patient else 0.0, self.patience)
            if wait > 0:
                # With a localizer, what blocks every way may have been sensed at a pose the
                # robot did not have (it was carried off, and the localizer has yet to notice);
                # among people, one may stand in the way: the robot stands and tries again for
                # a while (``patience``) before it gives up.
                if self._still_waiting(s, now, wait):
                    if self._give_room(s, pose, now):
                        return
                    # standing where it is, facing the way it meant to go, so that the
                    # scanner sees whether what blocks it has gone (a scan's side beams barely
                    # rise with the nod: they would not see the way clear again at the height
                    # it was blocked at)
                    bearing = self._bearing_of_the_way(s, pose)
                    s.reference = np.array([pose[0], pose[1], bearing])
                    s.turning = True
                    s.message = f"no path ({why}): standing, facing the way, trying again"
                    return
            s.status = FAILED
            s.message = f"no path to the goal ({why})"
            s.reference = pose.copy()
            s.end_wait(now)
        else:
            s.end_wait(now)
            s.plan, s.index = plan, 0
            if s.giving_room:                   # (the room given first: planned again there)
                s.message = f"replanned: {why}{how}; giving room first"
                return
            s.reference = self._first_reference(s, pose)
            s.message = f"replanned: {why}{how}"

    @staticmethod
    def _still_waiting(s: PlannerState, now: float, patience: float) -> bool:
        """A way found blocked at ``now``: whether to stand and try again (within
        ``patience`` [s] of the first try that found none). Half the patience gone, the map
        is cleared (the projector forgets what the sensors drew, the known map kept), once
        a wait."""
        if not math.isfinite(s.no_path_since):
            s.no_path_since = now
            s.waits += 1
        if now - s.no_path_since >= patience:
            return False
        if now - s.no_path_since >= patience / 2 and s.cleared_wait != s.waits:
            s.clearings += 1
            s.cleared_wait = s.waits
        return True

    def _give_room(self, s: PlannerState, pose, now: float) -> bool:
        """Whether the robot is giving room (or begins to: waited GIVE_ROOM_AFTER where it
        stands, and not yet from here): it turns to face the point GIVE_ROOM_M back along its
        trail, drives there, and plans again (:meth:`_follow_room`). False where it is not
        (too early, done from here already, or no trail that long)."""
        if s.giving_room:
            return True
        if not s.waited_by(now) - s.waited_before >= GIVE_ROOM_AFTER \
                or s.gave_room_from == s.stood_since:
            return False
        s.gave_room_from = s.stood_since
        back = np.vstack([pose[:2], s.trail[::-1]])
        along = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(back, axis=0).T))])
        if along[-1] < GIVE_ROOM_M:
            return False
        k = int(np.searchsorted(along, GIVE_ROOM_M))
        s.room = back[k].copy()
        s.trail = s.trail[:len(s.trail) - k + 1]    # (the way back is not the trail's)
        bearing = math.atan2(s.room[1] - pose[1], s.room[0] - pose[0])
        s.reference = np.array([pose[0], pose[1], bearing])
        s.turning = True
        s.message = "the way blocked: giving room, back along the way it came"
        return True

    def _follow_room(self, s: PlannerState, pose, now: float) -> None:
        """Giving room: facing the room's point (turned in place to it first), on to it;
        there, a new plan — and a new wait, its patience from the start, where it finds none
        (a recovery made: as Nav2's behaviour tree tries its planner afresh after each)."""
        offset = s.room - pose[:2]
        if math.hypot(*offset) < self.tolerance:
            s.room = np.full(2, np.nan)
            s.reference, s.turning = pose.copy(), False
            s.replan_due, s.last_replan = "room given", -math.inf
            s.end_wait(now)
            return
        bearing = math.atan2(offset[1], offset[0])
        if s.turning and abs(wrap_angle(s.reference[2] - pose[2], FLOAT)) >= TURNED:
            return                              # (still turning to face it)
        s.turning = abs(wrap_angle(bearing - pose[2], FLOAT)) >= TURNED
        s.reference = (np.array([pose[0], pose[1], bearing]) if s.turning
                       else np.array([*s.room, s.reference[2]]))

    @staticmethod
    def _extend_trail(s: PlannerState, pose, now: float) -> None:
        """The trail and where the robot stands (not while it gives room: that way back is
        along the trail already)."""
        if s.giving_room:
            return
        if not len(s.trail) or math.hypot(pose[0] - s.trail[-1, 0],
                                          pose[1] - s.trail[-1, 1]) >= TRAIL_STEP:
            s.trail = np.vstack([s.trail[-(TRAIL_POINTS - 1):], pose[:2]])
        if not math.hypot(pose[0] - s.stood_at[0], pose[1] - s.stood_at[1]) < STAND_RADIUS:
            s.stood_at, s.stood_since = pose[:2].copy(), now
            s.waited_before = s.waited_by(now)

    def _bearing_of_the_way(self, s: PlannerState, pose) -> float:
        """The bearing from ``pose`` of the way it meant to go: the last plan's first corner
        at least WAY_AHEAD from it (the goal without a plan)."""
        rest = s.remaining_path(pose)[1:] if s.status == FOLLOWING else np.zeros((0, 2))
        far = rest[np.hypot(*(rest - pose[:2]).T) >= WAY_AHEAD] if len(rest) else rest
        target = far[0] if len(far) else self.goal[:2]
        if math.hypot(target[0] - pose[0], target[1] - pose[1]) < 1e-6:
            return float(pose[2])
        return math.atan2(target[1] - pose[1], target[0] - pose[0])

    def _look_for_pose(self, s: PlannerState, status: LocalizationStatus, pose, now) -> None:
        """The localizer has no pose: turn in place; turned all round, move to where it sees
        the most room (for EXPLORE_TIME at most), then turn again."""
        if not s.localizing:
            s.localizing, s.turned, s.last_heading = True, 0.0, float(pose[2])
            s.explore, s.explore_since = np.full(2, np.nan), math.nan
        s.turned += abs(wrap_angle(float(pose[2]) - s.last_heading, FLOAT))
        s.last_heading = float(pose[2])
        target = np.array([status.explore_x, status.explore_y])
        if not np.all(np.isfinite(s.explore)) and s.turned >= LOOK_TURN \
                and np.all(np.isfinite(target)):
            s.explore, s.explore_since = target, now
        if np.all(np.isfinite(s.explore)):
            offset = s.explore - pose[:2]
            if math.hypot(*offset) > self.tolerance and now - s.explore_since < EXPLORE_TIME:
                s.turning = False
                s.reference = np.array([*s.explore, math.atan2(offset[1], offset[0])])
                s.message = "localizing: moving to see more of the building"
                return
            s.explore, s.explore_since, s.turned = np.full(2, np.nan), math.nan, 0.0
        s.turning = True
        s.reference = np.array([pose[0], pose[1], pose[2] + LOOK_STEP])
        s.message = "localizing: turning in place"

    def _localized(self, s: PlannerState, status: LocalizationStatus, pose, now, context):
        """The localizer tracks. Just relocalized (the estimate set anew): what was sensed at
        the old pose is dropped, and a plan being followed is made again from here."""
        relocalizations = int(status.relocalizations)
        if not s.localizing and relocalizations == s.relocalizations:
            return
        s.localizing, s.turning = False, False
        s.explore, s.explore_since = np.full(2, np.nan), math.nan
        if relocalizations != s.relocalizations:
            s.relocalizations = relocalizations
            s.memory = np.zeros((0, 3))
            # (the way it came, too, was at the pose it did not have, where the estimate
            # jumped: set anew by a few centimetres, the way back is still the way back)
            if not math.hypot(pose[0] - s.stood_at[0],
                              pose[1] - s.stood_at[1]) <= RELOCALIZED_JUMP:
                s.trail, s.room = np.zeros((0, 2)), np.full(2, np.nan)
        if s.status == FOLLOWING:
            # (on the next updates, patiently: the map may still hold what was drawn at the
            # wrong pose until the projector starts it again)
            s.replan_due, s.last_replan = "relocalized", -math.inf
            s.end_wait(now)                     # (the patience starts again from here)
        elif s.status == WAITING:
            s.reference = pose.copy()

    def _update(self, context, state):
        # Drake hands the update a copy of the current state: it is changed in place.
        s = state.get_mutable_abstract_state(int(self._state)).get_mutable_value()
        pose = np.asarray(self._pose.Eval(context))
        now = context.get_time()
        localization = eval_optional(self._localization, context)
        if localization is not None and s.status in (WAITING, FOLLOWING):
            status = LocalizationStatus(*localization.tolist())
            if int(status.state) != TRACKING:
                self._look_for_pose(s, status, pose, now)
                freeze(s.reference, s.first_plan_points, s.memory, s.explore)
                return
            self._localized(s, status, pose, now, context)
        if s.status == WAITING and not np.all(np.isfinite(s.reference)):
            s.reference = pose.copy()
            if self.face_goal and math.hypot(*(self.goal[:2] - pose[:2])) > 1e-6:
                s.reference[2] = math.atan2(self.goal[1] - pose[1], self.goal[0] - pose[0])
        if s.status == WAITING and now >= self.plan_time - 1e-9 \
                and now - s.last_replan >= self.replan_period:
            grid = self._map.Eval(context)
            s.map_occupied = grid.occupied_count()
            plan = self._plan(grid, s.memory[:, :2], pose,
                              expect_blocked=math.isfinite(s.no_path_since))
            if plan is None and self.patience > 0 and self._still_waiting(s, now, self.patience):
                # (people seen round the start in its sweep may block every way: stood for,
                # as a blocked way is, and tried again every replan_period)
                s.last_replan = now
                s.message = "no path from the start yet: standing, trying again"
            elif plan is None:
                s.status, s.message = FAILED, "no path from the start to the goal on the map"
                s.reference = pose.copy()
                s.end_wait(now)
            else:
                s.end_wait(now)
                s.status, s.plan, s.index = FOLLOWING, plan, 0
                s.first_plan_length, s.first_plan_points = plan.length, plan.points.copy()
                s.reference = self._first_reference(s, pose)
        elif s.status == FOLLOWING:
            last = len(s.plan.waypoints) - 1
            giving_room = s.giving_room
            if giving_room:
                self._follow_room(s, pose, now)
            elif s.turning and abs(wrap_angle(s.reference[2] - pose[2], FLOAT)) < TURNED \
                    and not math.isfinite(s.no_path_since):
                s.turning = False            # faced: on to the reference pose (not waiting)
                s.reference = s.plan.waypoints[s.index].copy()
            if not s.turning and not giving_room and s.index < last \
                    and math.hypot(*(pose[:2] - s.plan.waypoints[s.index, :2])) < self.tolerance:
                s.index += 1
                s.reference = s.plan.waypoints[s.index].copy()
                s.stalls = 0
                self._turn_at_corner(s, pose)
            # (at the goal: the controller at its reference, and that the last waypoint — not
            # the pose it stands and turns at while it waits for a way: that at_goal is not
            # the goal's; a run took the goal for reached 1.6 m short of it)
            if s.index == last and not s.turning \
                    and abs(s.reference[0] - s.plan.waypoints[last, 0]) < 1e-9 \
                    and abs(s.reference[1] - s.plan.waypoints[last, 1]) < 1e-9 and \
                    ControllerStatus(*self._controller_status.Eval(context)).at_goal > 0.5:
                s.status = REACHED
            held = (self._held_by_stop_zone(s, context, pose, now)
                    if s.status == FOLLOWING and not s.turning else None)
            if held and giving_room:
                s.room = np.full(2, np.nan)      # (held on the way back: it plans from here)
            if s.status == FOLLOWING and (held or now - s.last_replan >= self.replan_period):
                sensed = np.asarray(self._obstacles.Eval(context), float).reshape(-1, 2)
                grid = self._map.Eval(context)
                why = (held or s.replan_due or None
                       or ("trying again" if math.isfinite(s.no_path_since) else None)
                       or self._reason_to_replan(s, context, grid, pose, sensed))
                s.replan_due = ""
                if why is not None:
                    s.memory = merge_points(s.memory, sensed, now, 0.5 * grid.resolution)
                    self._replan(s, grid, pose, now, why, sensed,
                                 patient=localization is not None)
        if s.status in (WAITING, FOLLOWING) and np.all(np.isfinite(pose[:2])):
            self._extend_trail(s, pose, now)
        # Each update makes its arrays anew, never changes them: frozen, Drake's copies of
        # the state share them.
        freeze(s.reference, s.first_plan_points, s.memory, s.explore, s.trail, s.room,
               s.stood_at)
