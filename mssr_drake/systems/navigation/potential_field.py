"""Obstacle avoidance by potential field (§4, fig. 7–8) as a LeafSystem.

It keeps what the laser and the sonar ring see now, placed in the world by the pose
estimate at their times, and runs eq. 13–16 on it
(:mod:`mssr_drake.systems.navigation.potential_field_math`); it also watches for a
local minimum, which it flags for the planner.
"""

import dataclasses as dc
import math

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import BasicVector, LeafSystem

from mssr_drake.copying import CheapCopy, freeze
from mssr_drake.messages import FieldStatus, LaserScan
from mssr_drake.numeric import interpolate_poses, wrap_angle
from mssr_drake.scenario import NavigationParams, RobotParams
from mssr_drake.systems.navigation.planner_math import distances_to_path
from mssr_drake.systems.navigation.potential_field_math import (
    approach_time,
    person_gap,
    point_velocities,
    potential_field_command,
    sonar_point_W,
)
from mssr_drake.systems.navigation.projection_math import points_from_scan
from mssr_drake.systems.ports import eval_optional

#: Each laser point's velocity is found from the frame at least this long before [s] (the
#: last but one at the nod's 8 Hz: a person at 1.4 m/s has moved 0.17 m, less than its
#: radius, so that its front's nearest earlier points are its front's; the laser's noise is
#: 0.1 m/s of it), for the points within APPROACH_RANGE [m] of the robot and below
#: APPROACH_TOP [m], a point counting as moving at MOVING_SPEED [m/s] and no faster than
#: MAX_MOVING_SPEED (a runner's: a farther nearest point is another surface).
APPROACH_BASELINE, APPROACH_RANGE, APPROACH_TOP = 0.12, 4.0, 2.0
MOVING_SPEED, MAX_MOVING_SPEED = 0.3, 2.0
#: Each point's velocity is its neighbourhood's rigid motion within APPROACH_RIGID_RADIUS
#: [m] (a person's shoulder width and more: the whole front it is a point of; a walker
#: crossing the line of sight has little normal flow on its front, and was seen coming at
#: the robot 1.2 m off instead of 2.6).
APPROACH_RIGID_RADIUS = 0.3
#: Only the points this far [rad] inside the earlier frame's field of view are followed.
APPROACH_FOV_MARGIN = math.radians(10.0)
#: Where something was seen moving (a frame's moving points, three at least) is kept
#: MOVER_MEMORY [s] — longer than a walker's pause at its points (people.pause_max, 4 s) —
#: and a point of a new frame within MOVER_CONFIRM [m] of one is taken for a person
#: standing there, for ``navigation.social_distance``: a person's width and more — the
#: robot driving round a walker who stopped sees other sides of it than the front it saw
#: moving (at 0.15 m the walker was no longer taken for one, 14 cm off the robot's corner,
#: and it set off into the robot's side as it passed: seed 3685993406 of the blind study).
MOVER_MEMORY, MOVER_CONFIRM = 5.0, 0.3


@dc.dataclass
class FieldState(CheapCopy):
    laser_points: np.ndarray = dc.field(default_factory=lambda: np.zeros((0, 2)))
    laser_frame: int = -1
    laser_time: float = math.nan
    # the frame's returns below APPROACH_TOP (x, y) and their times, for what moves
    moving_points: np.ndarray = dc.field(default_factory=lambda: np.zeros((0, 2)))
    moving_times: np.ndarray = dc.field(default_factory=lambda: np.zeros(0))
    sonar_points: np.ndarray = dc.field(default_factory=lambda: np.full((0, 2), np.nan))
    sonar_times: np.ndarray = dc.field(default_factory=lambda: np.zeros(0))
    # rows (t, x, y, θ) of the pose estimate over the last 0.5 s (one array: Drake
    # copies the state at every update)
    history: np.ndarray = dc.field(default_factory=lambda: np.zeros((0, 4)))
    command: tuple = (0.0, 0.0)
    active: bool = False
    distance: float = math.inf
    local_minimum: bool = False
    # (start time, distance to the reference then, the reference (x, y))
    window: tuple = (math.nan, math.inf, None)
    # The outputs, as of the last update (frozen arrays: copies of the state share them):
    # every obstacle point not older than obstacle_memory, and the laser's alone.
    obstacles_now: np.ndarray = dc.field(default_factory=lambda: np.zeros((0, 2)))
    laser_now: np.ndarray = dc.field(default_factory=lambda: np.zeros((0, 2)))
    # The laser's recent frames near the robot: (frame time, points, each point's time),
    # the earliest first; when something moving comes at the robot [s] (inf: nothing
    # does), as of the frame approach_frame.
    recent: tuple = ()
    approach_time: float = math.inf
    approach_frame: int = -1
    # rows (frame time, x, y) of the points seen moving over the last MOVER_MEMORY (one
    # frozen array); the gap to the nearest person standing ahead, seen moving there (inf:
    # none)
    movers: np.ndarray = dc.field(default_factory=lambda: np.zeros((0, 3)))
    person_gap: float = math.inf
    laser_half_fov: float = math.pi / 2

    def obstacles(self, now: float, memory: float) -> np.ndarray:
        fresh = np.isfinite(self.sonar_times) & (now - self.sonar_times <= memory)
        sonar = self.sonar_points[fresh & np.all(np.isfinite(self.sonar_points), axis=1)]
        laser = self.laser_points if now - self.laser_time <= memory else np.zeros((0, 2))
        return np.vstack([laser, sonar])


class PotentialField(LeafSystem):
    """The potential field of §4 on the obstacles that the laser and the sonar ring see.

    .. pydrake_system::

        name: PotentialField
        input_ports:
        - pose
        - reference_pose
        - scan
        - sonar_ranges
        - sonar_times
        - plan (optional)
        output_ports:
        - twist
        - status
        - obstacles
        - laser_obstacles

    - ``pose``: the pose estimate; ``reference_pose``: the goal it attracts to
      (the planner's current reference pose).
    - ``scan``: the LMS frames (the sweep's and the fixed-pitch ones after it);
      returns between ``z_min`` and ``z_max`` above the floor are obstacles.
    - ``plan``: the planner's :class:`~mssr_drake.messages.PlannerState`; with it (and
      ``field_path_margin`` ≥ 0)
      only the obstacles near the path still to drive count (within ``path_clearance``,
      the footprint's radius by default, and the margin).
    - ``sonar_ranges`` / ``sonar_times``: the ring's last echoes and their times
      (an echo beyond ``sonar_obstacle_range`` is not an obstacle: the near ones
      are the sonar's, the far ones the laser's).
    - ``twist``: (v, ω) of eq. 13–16; ``status``: a
      :class:`~mssr_drake.messages.FieldStatus` vector (active, distance from the
      body to the nearest obstacle in view [m], local_minimum, time of the last
      laser frame, time of the last sonar echo).
    - ``obstacles``: the obstacle points as of the last update (none older than
      ``obstacle_memory`` then), (n, 2) world (abstract);
      ``laser_obstacles``: the laser's alone (a sonar echo is placed on its beam's
      axis, up to its half-angle off: good for keeping away, not for a map).
    """

    def __init__(self, *, params: NavigationParams, robot: RobotParams, geometry, period: float,
                 z_min: float = 0.05, z_max: float | None = None,
                 path_clearance: float | None = None):
        LeafSystem.__init__(self)
        self.params, self.robot, self.geometry = params, robot, geometry
        self.body_radius = geometry.footprint_radius
        # how near the path an obstacle counts (plus field_path_margin): the footprint's
        # circle, or, where the plan may pass a door straight through (narrow passages),
        # the body's half width — the door's jambs, which the plan clears, do not count
        self.path_clearance = self.body_radius if path_clearance is None else path_clearance
        self.z_min = z_min
        self.z_max = geometry.height + 0.05 if z_max is None else z_max
        names = list(geometry.sonars)
        self.sonar_positions = np.array([geometry.sonars[n][0] for n in names]).reshape(-1, 3)
        self.sonar_yaws = np.array([geometry.sonars[n][1] for n in names])
        self._pose = self.DeclareVectorInputPort("pose", 3)
        self._reference = self.DeclareVectorInputPort("reference_pose", 3)
        self._scan = self.DeclareAbstractInputPort("scan", Value(LaserScan()))
        self._sonar_ranges = self.DeclareVectorInputPort("sonar_ranges", len(names))
        self._sonar_times = self.DeclareVectorInputPort("sonar_times", len(names))
        self._plan = self.DeclareAbstractInputPort("plan", Value(object()))
        initial = FieldState(sonar_points=np.full((len(names), 2), np.nan),
                             sonar_times=np.full(len(names), np.nan))
        self._state = self.DeclareAbstractState(Value(initial))
        ticket = {self.abstract_state_ticket(self._state)}
        self.DeclareVectorOutputPort("twist", BasicVector(2), lambda c, o: o.SetFromVector(
            self._get(c).command), prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("status", BasicVector(len(FieldStatus._fields)),
                                     self._calc_status,
                                     prerequisites_of_calc=ticket)
        self.DeclareAbstractOutputPort(
            "obstacles", lambda: Value(np.zeros((0, 2))),
            lambda c, out: out.set_value(self._get(c).obstacles_now),
            prerequisites_of_calc=ticket)
        self.DeclareAbstractOutputPort(
            "laser_obstacles", lambda: Value(np.zeros((0, 2))),
            lambda c, out: out.set_value(self._get(c).laser_now),
            prerequisites_of_calc=ticket)
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._update)

    def _get(self, context) -> FieldState:
        return context.get_abstract_state(int(self._state)).get_value()

    def _calc_status(self, context, out):
        s = self._get(context)
        last_sonar = np.nanmax(s.sonar_times) if np.isfinite(s.sonar_times).any() else math.nan
        out.SetFromVector(FieldStatus(active=float(s.active), distance=s.distance,
                                      local_minimum=float(s.local_minimum),
                                      laser_time=s.laser_time, sonar_time=last_sonar,
                                      approach_time=s.approach_time,
                                      person_gap=s.person_gap))

    def _pose_at(self, s: FieldState, times, pose_now):
        if len(s.history) < 2:
            return np.broadcast_to(pose_now, np.shape(times) + (3,))
        return interpolate_poses(times, s.history[:, 0], s.history[:, 1:])

    def _ways_on(self, s: FieldState, pose) -> list:
        """The robot's velocities (x, y) [m/s] to judge what moves by, besides standing: as
        it goes now (the estimate over the last 0.2 s or so), and at full speed ahead (as it
        would go on, standing now: else it would stop behind a slower walker, go, close in
        and stop again)."""
        ahead = self.robot.max_linear_speed * np.array([math.cos(pose[2]), math.sin(pose[2])])
        h = s.history
        if len(h) < 2:
            return [ahead]
        k = max(0, int(np.searchsorted(h[:, 0], h[-1, 0] - 0.2)) - 1)
        dt = h[-1, 0] - h[k, 0]
        return [ahead] + ([(h[-1, 1:3] - h[k, 1:3]) / dt] if dt > 0 else [])

    def _watch_approach(self, s: FieldState, now, pose) -> None:
        """``s.approach_time``: when something moving — a person — comes within
        ``give_way_margin`` of the footprint's circle, were the robot to stand or to drive
        on as it does (:func:`approach_time`): each point
        of the laser's new frame moving as :func:`point_velocities` finds from the frame of
        about APPROACH_BASELINE before (the laser's alone: a sonar echo is placed on its
        beam's axis, up to its half-angle off, and would seem to move). Kept with the frame
        while it is fresh."""
        if now - s.laser_time > self.params.obstacle_memory:
            s.approach_time, s.person_gap = math.inf, math.inf
        if (self.params.give_way_time <= 0 and self.params.social_distance <= 0) \
                or s.laser_frame == s.approach_frame:
            return
        s.approach_frame = s.laser_frame
        recent = tuple(r for r in s.recent if s.laser_time - r[0] <= 2 * APPROACH_BASELINE)
        then = [r for r in recent if s.laser_time - r[0] >= APPROACH_BASELINE]
        rel = s.moving_points - pose[:2]
        near = np.einsum("ij,ij->i", rel, rel) <= APPROACH_RANGE ** 2
        points, times = s.moving_points[near], s.moving_times[near]
        s.approach_time = math.inf
        if then and len(points):
            _, points_then, times_then, pose_then = then[-1]
            # only where the earlier frame looked (turning, the laser sweeps new surfaces
            # into view, their nearest earlier points another surface's)
            seen = np.abs(wrap_angle(np.arctan2(points[:, 1] - pose_then[1],
                                                points[:, 0] - pose_then[0]) - pose_then[2])) \
                <= s.laser_half_fov - APPROACH_FOV_MARGIN
            velocities = point_velocities(points[seen], times[seen], points_then, times_then,
                                          max_speed=MAX_MOVING_SPEED,
                                          min_interval=APPROACH_BASELINE / 2, about=pose[:2],
                                          rigid_radius=APPROACH_RIGID_RADIUS)
            if self.params.give_way_time > 0:
                s.approach_time = approach_time(points[seen], velocities, pose,
                                                self.body_radius + self.params.give_way_margin,
                                                min_speed=MOVING_SPEED,
                                                robot_velocities=self._ways_on(s, pose))
            speed2 = np.einsum("ij,ij->i", velocities, velocities)
            moving = points[seen][np.isfinite(speed2) & (speed2 > MOVING_SPEED ** 2)]
            if len(moving) >= 3 and self.params.social_distance > 0:
                s.movers = np.vstack([s.movers, np.column_stack(
                    [np.full(len(moving), s.laser_time), moving])])
        self._watch_people(s, points, pose)
        freeze(points, times)
        s.recent = recent + ((s.laser_time, points, times, tuple(pose.tolist())),)

    def _watch_people(self, s: FieldState, points, pose) -> None:
        """``s.person_gap``: the gap to a person standing ahead within
        ``social_distance`` of the footprint's circle, seen moving in the last MOVER_MEMORY
        (:func:`person_gap`)."""
        s.person_gap = math.inf
        if self.params.social_distance <= 0:
            return                  # (nothing remembered: no social distance kept)
        s.movers = s.movers[s.laser_time - s.movers[:, 0] <= MOVER_MEMORY]
        freeze(s.movers)
        if len(s.movers):
            s.person_gap = person_gap(points, s.movers[:, 1:], pose, self.body_radius,
                                      confirm=MOVER_CONFIRM,
                                      reach=self.params.social_distance)

    def _update(self, context, state):
        # Drake hands the update a copy of the current state: it is changed in place.
        s = state.get_mutable_abstract_state(int(self._state)).get_mutable_value()
        now = context.get_time()
        pose = np.asarray(self._pose.Eval(context), float)
        h = s.history
        s.history = np.concatenate((h[np.searchsorted(h[:, 0], now - 0.5, side="right"):],
                                    ((now, *pose),)))
        scan = self._scan.Eval(context)
        if scan.frame >= 0 and scan.frame != s.laser_frame:
            poses = self._pose_at(s, scan.beam_times, pose)
            points, _, _ = points_from_scan(scan, poses, self.geometry)
            keep = np.all(np.isfinite(points), axis=1) & (points[:, 2] >= self.z_min) \
                & (points[:, 2] <= self.z_max)
            s.laser_points, s.laser_frame, s.laser_time = points[keep, :2], scan.frame, scan.time
            # (what moves is followed up to a standing person's height: a nodding scan's
            # far beams pass over the obstacles' band)
            tall = np.all(np.isfinite(points), axis=1) & (points[:, 2] >= self.z_min) \
                & (points[:, 2] <= APPROACH_TOP)
            s.moving_points = points[tall, :2]
            s.moving_times = np.broadcast_to(np.asarray(scan.beam_times, float),
                                             len(points))[tall]
            if len(scan.angles):        # the field of view (LMS angles: 90° ahead)
                s.laser_half_fov = float(np.max(np.abs(np.asarray(scan.angles) - math.pi / 2)))
        times = np.asarray(self._sonar_times.Eval(context), float)
        new = np.isfinite(times) & ~(times == s.sonar_times)
        if new.any():
            ranges = np.asarray(self._sonar_ranges.Eval(context), float)
            ranges = np.where(ranges <= self.params.sonar_obstacle_range, ranges, np.nan)
            fresh = np.flatnonzero(new)
            poses = self._pose_at(s, times[fresh], pose).tolist()
            s.sonar_points, s.sonar_times = s.sonar_points.copy(), s.sonar_times.copy()
            for k, pose_k in zip(fresh.tolist(), poses):
                s.sonar_points[k] = sonar_point_W(ranges[k].item(), pose_k,
                                                  self.sonar_positions[k, :2].tolist(),
                                                  self.sonar_yaws[k].item())
                s.sonar_times[k] = times[k].item()
        reference = np.asarray(self._reference.Eval(context), float)
        obstacles = s.obstacles(now, self.params.obstacle_memory)
        s.obstacles_now = obstacles
        s.laser_now = (s.laser_points if now - s.laser_time <= self.params.obstacle_memory
                       else np.zeros((0, 2)))
        self._watch_approach(s, now, pose)
        # Each update makes its arrays anew, never changes them: frozen, Drake's copies of
        # the state share them.
        freeze(s.obstacles_now, s.laser_now, s.laser_points, s.moving_points, s.moving_times,
               s.history, s.sonar_points, s.sonar_times)
        plan = (eval_optional(self._plan, context)
                if self.params.field_path_margin >= 0 and len(obstacles) else None)
        if plan is not None:
            path = plan.remaining_path(pose)
            if len(path) >= 2:
                near = distances_to_path(path, obstacles) \
                    < self.path_clearance + self.params.field_path_margin
                obstacles = obstacles[near]
        cmd = potential_field_command(pose, reference[:2], obstacles, self.params, self.robot,
                                      self.body_radius)
        s.command, s.active, s.distance = (cmd["v"], cmd["omega"]), cmd["active"], cmd["distance"]
        # Local minima: no progress towards the reference while the field steers.
        # (A window per reference: a field that flips on and off is still watched.)
        to_ref = math.hypot(*(reference[:2] - pose[:2]))
        start, d_then, ref_then = s.window
        same_ref = ref_then is not None and abs(ref_then[0] - reference[0]) < 1e-9 \
            and abs(ref_then[1] - reference[1]) < 1e-9
        if not same_ref or not math.isfinite(start):
            s.window, s.local_minimum = (now, to_ref, tuple(reference[:2].tolist())), False
        elif now - start >= self.params.stall_time:
            s.local_minimum = cmd["active"] and d_then - to_ref < self.params.stall_progress
            s.window = (now, to_ref, tuple(reference[:2].tolist()))
