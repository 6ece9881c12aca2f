"""The arbiter and the safety limits between the planners and the wheels (docs/paper.md,
interpretations).

- the arbiter: the Lyapunov controller tracks the planner's reference poses;
  inside d_0 of an obstacle in view the potential field takes over (§4);
- velocity limits (the robot's v and ω, then its wheel speeds, as the
  controller's own) and acceleration limits (a slew per period);
- a stop zone: no forward motion while an obstacle is within ``stop_distance``
  ahead of the body in its width, and no more speed than stops the robot
  within what is left of its braking distance;
- a turn guard: no turn that would sweep the body's corners to within
  ``TURN_MARGIN`` of a sensed point (and nearer than they are), over the time it
  takes to stop turning — nor, localized on the building's map, of an occupied cell of the
  navigation map (half a cell's diagonal more): a wall or a jamb beside or behind the body,
  where no sensor looks; such a turn is slowed (``TURN_SLOWDOWN``: a slower turn stops
  sooner) until its sweep is clear, and not made if none is;
  with the turn barred and no way ahead (held by the stop zone) for ``PIN_TIME``, the robot
  backs out ``BACKUP_DISTANCE`` along the way it came — asked to turn in place with the way
  ahead free, it edges that far ahead instead (not within ``BACK_OUT_AFTER_GIVE_WAY`` of
  giving way: what came may be behind it now);
- giving way: the robot stands while the potential field sees something moving that
  would come within ``give_way_margin`` of it within ``give_way_time`` beyond its time to
  stop (a person walking at it: the stop zone sees only what the robot drives at), and
  ``GIVE_WAY_HOLD`` after; standing, it goes on only once nothing would come within
  ``give_way_time`` beyond its time to stop from full speed;
- a social distance: no driving on toward a person standing ahead within
  ``social_distance`` of the footprint's circle who was seen moving in the last seconds (the
  potential field's ``person_gap``): a walker who stops beside the robot may walk on into it;
  turning is left to the turn guard, and the back-out waits as after giving way;
- no faster than ``BACKUP_SPEED`` backwards: nothing senses behind the robot;
- a watchdog: a pose estimate or sensor that stopped coming (its latest older
  than ``watchdog_timeout``) ramps the speed to zero at the deceleration limit
  (and holds it there until it comes again);
- braking: stopping for something in the way or coming (giving way, the stop zone, the
  social distance), the speed comes down at ``braking_deceleration`` rather than the
  acceleration limit's comfort slew.

The math is :mod:`mssr_drake.systems.navigation.safety_math`.
"""

import math

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import BasicVector, LeafSystem

from mssr_drake.messages import TRACKING, FieldStatus, LocalizationStatus, SafetyStatus
from mssr_drake.numeric import FLOAT
from mssr_drake.scenario import NavigationParams, RobotParams
from mssr_drake.systems.navigation.lyapunov_math import wheel_speed_command
from mssr_drake.systems.navigation.safety_math import (
    body_distances,
    free_distance_behind,
    free_distances,
    in_body_frame,
    limit_twist,
    turn_sweeps_into,
)

#: A turn that would bring the body nearer than this [m] to a sensed point (and nearer than
#: it is) is not made: its corners sweep the footprint's circle, beyond the stop zone's strip.
TURN_MARGIN = 0.01
#: The turn guard tries the turn asked for at these shares of its rate, the first that
#: stops clear of what is there taken (a robot 1 cm from clear of a wall with a fast turn's
#: sweep barred stood there, turning barred, backing out and driving back in).
TURN_SLOWDOWN = (1.0, 0.5, 0.25, 0.125, 0.0625)
#: Held by the stop zone with the turn barred this long [s], the robot backs out
#: BACKUP_DISTANCE [m] at BACKUP_SPEED [m/s].
PIN_TIME, BACKUP_DISTANCE, BACKUP_SPEED = 1.0, 0.15, 0.05
#: Giving way, the robot stands this long [s] after the last sight of what came at it.
GIVE_WAY_HOLD = 0.5
#: A back-out waits this long [s] after the robot last gave way: what came at it may have
#: walked round it, behind, where nothing looks (a walker from behind met a back-out).
BACK_OUT_AFTER_GIVE_WAY = 2.0
from mssr_drake.systems.ports import eval_optional


class SafetyArbiter(LeafSystem):
    """Chooses the controller's or the potential field's command and makes it safe.

    .. pydrake_system::

        name: SafetyArbiter
        input_ports:
        - controller_twist
        - field_twist
        - field_status
        - pose
        - obstacles
        - estimate_time (optional)
        - navigation_map (optional)
        - localization_status (optional)
        output_ports:
        - wheel_speed_command
        - twist_command
        - safety_status

    - ``controller_twist``: the Lyapunov controller's (v, ω); ``field_twist``
      and ``field_status`` the potential field's (active, distance, …, the
      times of its last laser frame and sonar echo).
    - ``pose``, ``obstacles``: the estimate and the sensed points, for the stop zone.
    - ``estimate_time``: the time the pose estimate is of (the EKF's), for the
      watchdog; left unconnected, only the sensors are watched.
    - ``navigation_map``: the navigation map (an OccupancyGrid), for the turn guard: its
      occupied cells round the body; left unconnected, the sensed points alone. Read only
      where the pose is known on the building's map: ``localization_status`` (the map
      localizer's) tracking — and no cell inside the body (a body does not stand in a wall:
      the pose or the map is off there).
    - ``wheel_speed_command`` (ω_R, ω_L), ``twist_command`` (v, ω): the command.
    - ``safety_status``: a :class:`~mssr_drake.messages.SafetyStatus` vector (source: 0
      controller, 1 potential field; stop zone on; watchdog tripped; free distance
      ahead [m]).

    A periodic update every ``period`` holds the command (one period after
    its inputs: the explicit zero-order hold of the sampled stages).
    """

    def __init__(self, *, params: NavigationParams, robot: RobotParams, geometry, period: float,
                 watch_sensors: bool = True):
        LeafSystem.__init__(self)
        self.params, self.robot, self.period = params, robot, period
        # The stop zone: the strip the body sweeps going forward (its SDF's extent, 3 cm more
        # each side).
        self.half_width = geometry.half_width + 0.03
        self.front = geometry.front
        # the turn guard: the body itself (its rectangle), kept TURN_MARGIN clear
        self.rear, self.geometry_half_width = geometry.rear, geometry.half_width
        self.body = dict(front=self.front, rear=self.rear, half_width=self.geometry_half_width)
        self.watch_sensors = watch_sensors
        self._controller = self.DeclareVectorInputPort("controller_twist", 2)
        self._field = self.DeclareVectorInputPort("field_twist", 2)
        self._field_status = self.DeclareVectorInputPort("field_status",
                                                         len(FieldStatus._fields))
        self._pose = self.DeclareVectorInputPort("pose", 3)
        self._obstacles = self.DeclareAbstractInputPort("obstacles", Value(np.zeros((0, 2))))
        self._estimate_time = self.DeclareVectorInputPort("estimate_time", 1)
        self._map = self.DeclareAbstractInputPort("navigation_map", Value(object()))
        self._localization = self.DeclareVectorInputPort("localization_status",
                                                         len(LocalizationStatus._fields))
        # (the body's circle: the turn guard reads the map's cells within it and what the
        # turn's arc adds)
        self.reach = math.hypot(max(geometry.front, -geometry.rear), geometry.half_width)
        # twist (2), wheels (2), status (SafetyStatus)
        self._state = self.DeclareDiscreteState(np.array(
            [0.0, 0.0, 0.0, 0.0, *SafetyStatus(source=0.0, stop_zone=0.0, watchdog=0.0,
                                               free_distance=np.inf)]))
        # (the time the robot was first found pinned, NaN: it is not; how far it has moved
        # out; which way: −1 back, +1 ahead)
        self._pin = self.DeclareDiscreteState(np.array([np.nan, 0.0, -1.0]))
        # (giving way until this time [s])
        self._give_way = self.DeclareDiscreteState(np.array([np.nan]))
        ticket = {self.discrete_state_ticket(self._state)}
        self.DeclareVectorOutputPort("twist_command", BasicVector(2), lambda c, o: o.SetFromVector(
            c.get_discrete_state(self._state).value()[0:2]), prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("wheel_speed_command", BasicVector(2),
                                     lambda c, o: o.SetFromVector(
                                         c.get_discrete_state(self._state).value()[2:4]),
                                     prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort(
            "safety_status", BasicVector(len(SafetyStatus._fields)), lambda c, o: o.SetFromVector(
                c.get_discrete_state(self._state).value()[4:]), prerequisites_of_calc=ticket)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)

    def _stale(self, context, status: FieldStatus) -> bool:
        now = context.get_time()
        timeout = self.params.watchdog_timeout
        # A stream that has not started yet (the laser before its sweep) is not stale: it
        # is one that stopped that trips the watchdog.
        if self.watch_sensors:
            for t in (status.laser_time, status.sonar_time):
                if math.isfinite(t) and now - t > timeout:
                    return True
        estimate_time = eval_optional(self._estimate_time, context)
        if estimate_time is None:
            return False
        t = estimate_time[0].item()
        return math.isfinite(t) and now - t > timeout

    def _map_cells(self, context, pose, v: float, horizon: float):
        """The turn guard's navigation-map cells: the occupied cells' centres round the body
        that a turn's sweep over ``horizon`` may reach, and their margin (half a cell's
        diagonal more: the face lies within the cell); None where the map bars nothing."""
        localization = eval_optional(self._localization, context)
        if localization is None or int(LocalizationStatus(*localization).state) != TRACKING:
            # (only on the building's map, tracking: where the pose is not known, nor is what
            # is beside it; a map of the robot's own, drawn from a drifting estimate, barred
            # turns in doors and slowed a building run by a third)
            return None
        grid = eval_optional(self._map, context)
        if grid is None or not hasattr(grid, "occupied_near"):
            return None
        reach = self.reach + abs(v) * horizon + TURN_MARGIN + grid.resolution
        cells = grid.occupied_near(pose[:2], reach)
        if not len(cells) or np.any(body_distances(in_body_frame(pose, cells), **self.body)
                                    < 0.0):
            return None
        return cells, TURN_MARGIN + grid.resolution * math.sqrt(0.5)

    def _free_behind(self, context, pose, obstacles) -> float:
        """How far [m] the robot can back straight out, kept TURN_MARGIN clear of the sensed
        points and of the map's walls behind it (nothing senses there: backing out along
        the way it came, a robot that had turned in a corner met the wall behind it)."""
        free = free_distance_behind(pose, obstacles, **self.body, margin=TURN_MARGIN)
        map_cells = self._map_cells(context, pose, BACKUP_SPEED, BACKUP_DISTANCE / BACKUP_SPEED)
        if map_cells is not None:
            cells, margin = map_cells
            free = min(free, free_distance_behind(pose, cells, **self.body,
                                                  margin=margin))
        return free

    def _gives_way(self, context, status: FieldStatus, v_now: float, discrete_state) -> bool:
        """Whether the robot stands for something coming at it (and the hold's end kept)."""
        if self.params.give_way_time <= 0:
            return False
        now = context.get_time()
        until = context.get_discrete_state(self._give_way).value()[0].item()
        # the time to stop from the speed now; standing already, from the full speed it
        # would be at again (else it would stop, go, and stop again as the person comes)
        speed = self.robot.max_linear_speed if now < until else abs(v_now)
        # (the approach as of the field's last laser frame, aged to now)
        age = now - status.laser_time if math.isfinite(status.laser_time) else 0.0
        if status.approach_time - max(age, 0.0) <= self.params.give_way_time \
                + speed / self.params.max_linear_acceleration:
            until = now + GIVE_WAY_HOLD
            discrete_state.get_mutable_vector(self._give_way).SetFromVector([until])
        return now < until

    def _update(self, context, discrete_state):
        # Python floats throughout (numpy scalars are slow in scalar arithmetic).
        previous = context.get_discrete_state(self._state).value()[0:2].tolist()
        status = FieldStatus(*self._field_status.Eval(context).tolist())
        field_active = status.active > 0.5
        v, omega = (self._field if field_active else self._controller).Eval(context).tolist()
        if not (math.isfinite(v) and math.isfinite(omega)):
            v, omega = 0.0, 0.0
        # Nothing senses behind the robot: it backs no faster than BACKUP_SPEED (a pose
        # controller swinging onto its reference backed a robot into a wall at 0.44 m/s).
        v = max(v, -BACKUP_SPEED)
        pose = self._pose.Eval(context).tolist()
        obstacles = self._obstacles.Eval(context)
        # (turning: what lies on the arc it turns on counts too)
        free, on_arc = free_distances(pose, obstacles, half_width=self.half_width,
                                      front=self.front,
                                      curvature=omega / v if v > 0 and omega != 0 else 0.0)
        free = min(free, on_arc)
        stop_zone = free < self.params.stop_distance
        # a person who walked here stands by (the field's person_gap): it may walk on into
        # the robot — asked to drive on at it or not, the robot does not back out past it
        # either (a back-out waits as after giving way)
        person_by = status.person_gap < self.params.social_distance
        asked_on = v > 0.0
        if v > 0:
            if stop_zone:
                v = 0.0
            else:   # slow enough to stop within the free distance that is left
                room = max(0.0, free - self.params.stop_distance)
                v = min(v, math.sqrt(2 * self.params.max_linear_acceleration * room))
        # The turn guard: a turn whose sweep until it could stop would bring a corner into
        # what is there is slowed until it would not (a slower turn stops sooner: beside a
        # wall the robot turns a few degrees at a time), and not made if none would do.
        # (the sweep at the rate it turns now where that is faster the same way: it slows
        # at the angular acceleration limit)
        # (the map's cells read once, for the first trial's sweep, the longest)
        barred, checked, map_cells, map_read = False, None, None, False
        body = self.body
        for slower in TURN_SLOWDOWN if omega != 0.0 else ():
            trial = omega * slower
            sweep = (math.copysign(max(abs(trial), abs(previous[1])), trial)
                     if trial * previous[1] > 0.0 else trial)
            if sweep != checked:          # (turning faster now than asked: one check)
                checked = sweep
                horizon = abs(sweep) / self.params.max_angular_acceleration + self.period
                barred = turn_sweeps_into(pose, obstacles, v, sweep, horizon, **body,
                                          margin=TURN_MARGIN)
                if not barred and not map_read:
                    map_cells, map_read = self._map_cells(context, pose, v, horizon), True
                if not barred and map_cells is not None:
                    cells, margin = map_cells
                    barred = turn_sweeps_into(pose, cells, v, sweep, horizon, **body,
                                              margin=margin)
            if not barred:
                omega = trial
                break
        if barred:
            omega = 0.0         # the turn would sweep a corner into what is there
        give_way = self._gives_way(context, status, previous[0], discrete_state)
        keep_off = person_by and asked_on
        if keep_off:
            v = 0.0
        if person_by:
            until = discrete_state.get_mutable_vector(self._give_way)
            if not until.GetAtIndex(0) >= context.get_time():
                until.SetAtIndex(0, context.get_time())   # (the back-out waits as after one)
        pinned_since, moved_m, way = context.get_discrete_state(self._pin).value().tolist()
        pinned = barred and v <= 0.0
        if give_way:
            # (standing for what comes: the back-out waits too; one begun, and no longer
            # pinned, is given up — resumed later it backed into a walker from behind, the
            # way it had chosen no longer the way out)
            if not pinned:
                pinned_since, moved_m = math.nan, 0.0
        elif moved_m > 0.0 or pinned:
            # Pinned: the turn barred and no way ahead (held by the stop zone), or a turn in
            # place asked for beside a wall (it stood 86 s in a door, turning barred). After
            # PIN_TIME it moves BACKUP_DISTANCE at BACKUP_SPEED, then tries again: held by
            # the stop zone, back along the way it came (as Nav2's back-up recovery: nothing
            # senses behind the robot, but it has just driven through there); with the way
            # ahead free, ahead, where the laser and the stop zone look (backing out of a
            # turn in place met a walker from behind).
            now = context.get_time()
            if not math.isfinite(pinned_since):
                pinned_since = now
            gave_way_until = context.get_discrete_state(self._give_way).value()[0].item()
            if moved_m == 0.0:
                way = 1.0 if not stop_zone and free >= self.params.stop_distance \
                    + BACKUP_DISTANCE else -1.0
            due = now - pinned_since >= PIN_TIME and not (
                now < gave_way_until + BACK_OUT_AFTER_GIVE_WAY)
            if way > 0 and stop_zone:                 # (something came in ahead: stand)
                v, omega, pinned_since, moved_m = 0.0, 0.0, math.nan, 0.0
            elif due and way < 0 and self._free_behind(context, pose, obstacles) \
                    < BACKUP_SPEED * self.period:
                # (a wall or a point just behind: out as far as it goes — or, not moved yet,
                # it stands pinned and tries again after PIN_TIME: what holds it may go)
                v, omega, pinned_since, moved_m = 0.0, 0.0, (
                    math.nan if moved_m > 0.0 else now), 0.0
            elif due:
                v, omega = way * BACKUP_SPEED, 0.0
                moved_m += BACKUP_SPEED * self.period
                if moved_m >= BACKUP_DISTANCE:      # out: free to try again
                    pinned_since, moved_m = math.nan, 0.0
            elif moved_m > 0.0:
                v, omega = 0.0, 0.0     # (a move begun, paused: it stands)
                if not pinned:          # (… or, no longer pinned, gives it up)
                    pinned_since, moved_m = math.nan, 0.0
        else:
            pinned_since = math.nan
        discrete_state.get_mutable_vector(self._pin).SetFromVector([pinned_since, moved_m, way])
        stale = self._stale(context, status)
        if stale or give_way:
            v, omega = 0.0, 0.0
        # (stopping for what is in the way or coming: braking; a stale input ramps down)
        braking = (give_way or keep_off or stop_zone) and not stale
        v, omega = limit_twist(v, omega, previous, self.period, self.params, self.robot,
                               braking=braking)
        # the wheel-speed limit, the controller's own: one factor for both wheels (the
        # path's curvature is kept)
        wR, wL, v, omega = wheel_speed_command(v, omega, self.robot, FLOAT)
        discrete_state.get_mutable_vector(self._state).SetFromVector(
            [v, omega, wR, wL, *SafetyStatus(source=float(field_active), stop_zone=float(stop_zone),
                                             watchdog=float(stale), free_distance=min(free, 1e6),
                                             give_way=float(give_way or keep_off))])
