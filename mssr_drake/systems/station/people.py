"""People walking in the simulated building, as one system whose output every sensor of the
station casts against (the math: :mod:`mssr_drake.systems.station.people_math`).
"""

import dataclasses as dc
import functools
import math

import numpy as np
from numba import njit
from pydrake.common.value import Value
from pydrake.systems.framework import BasicVector, LeafSystem

from mssr_drake.copying import CheapCopy
from mssr_drake.grid_search import regions
from mssr_drake.scenario import PeopleParams, ScenarioError
from mssr_drake.systems.station import people_math as pm
from mssr_drake.world import World, obstacle_cells

#: The floor plan the people walk on is made at this resolution [m].
WALK_RESOLUTION = 0.1
#: A random walker's next point is at least this far [m] from where it stands.
MIN_WALK = 3.0
#: Draws of a random point before a walker gives up for this time (and stands).
DRAWS = 50
#: A walker that has come no nearer the point it heads for by STALL_PROGRESS [m] in STALL_S
#: [s] (held in a corner by the social force, or by the robot) gives that walk up and takes
#: its next one.
STALL_S = 4.0
STALL_PROGRESS = 0.2
#: The ways out a walker cornered by the robot tries, besides along the wall [rad].
ESCAPES = np.radians(np.arange(0.0, 360.0, 22.5))


def _frozen(path: np.ndarray) -> np.ndarray:
    """A walk's path as the state keeps it, (m, 3): each point (x, y) and the length of the
    path from it to the end [m]; never changed once made, so its copies share it
    (:func:`mssr_drake.copying.freeze`)."""
    path = np.asarray(path, float).reshape(-1, 2)
    left = np.zeros(len(path))
    left[:-1] = np.cumsum(np.hypot(*np.diff(path, axis=0).T)[::-1])[::-1]
    kept = np.column_stack([path, left])   # (its own data: a frozen view would be copied)
    kept.flags.writeable = False
    return kept


class RandomStream:
    """A numpy Generator's stream (PCG64) kept in state as its bit generator's state: a copy
    copies those few integers (copying a Generator costs 0.1 ms, and Drake copies the state
    at every update); the Generator is made again only to draw (``integers``, ``uniform``),
    and draws exactly what the Generator would have."""

    def __init__(self, rng: np.random.Generator):
        self.state = rng.bit_generator.state
        self._rng = rng

    def _generator(self) -> np.random.Generator:
        if self._rng is None:
            bits = np.random.PCG64(0)
            bits.state = self.state
            self._rng = np.random.Generator(bits)
        return self._rng

    def _draw(self, method, *args):
        rng = self._generator()
        value = getattr(rng, method)(*args)
        self.state = rng.bit_generator.state
        return value

    def integers(self, *args):
        return self._draw("integers", *args)

    def uniform(self, *args):
        return self._draw("uniform", *args)

    def __deepcopy__(self, memo):
        new = object.__new__(RandomStream)
        new.state = self.state     # (never changed in place: a draw replaces it with a new one)
        new._rng = None
        return new


@dc.dataclass
class WalkersState(CheapCopy):
    """Each person's position and velocity (k, 2), its path (m, 3: x, y and the way left
    from there, :func:`_frozen`) and the leg it walks
    (the index of the path's point it heads for), when its pause ends, its preferred speed,
    its route (−1: a random walker) and the route's waypoint it last stood at; the random
    stream that draws the walks; when the state was last moved; and each walker's nearest
    approach yet to the point it heads for, and when (its stall check)."""

    position: np.ndarray
    velocity: np.ndarray
    paths: list
    leg: np.ndarray
    pause_until: np.ndarray
    speed: np.ndarray
    route_index: np.ndarray
    route_pos: np.ndarray
    rng: RandomStream
    time: float = 0.0
    nearest: np.ndarray = None
    nearest_time: np.ndarray = None
    robot_xy: np.ndarray = None


@dc.dataclass(frozen=True)
class FloorPlan:
    """Where people may stand: ``free`` cells (row i: y) of ``resolution`` [m] from
    ``origin``; ``cells`` (n, 2) the free cells' centres [m]."""

    free: np.ndarray
    origin: np.ndarray
    resolution: float
    cells: np.ndarray

    def centre_of(self, xy) -> np.ndarray:
        """The centre of the cell a point (2,) lies in."""
        xy = np.asarray(xy, float)
        return self.origin + (np.floor((xy - self.origin) / self.resolution) + 0.5) \
            * self.resolution

    @functools.cached_property
    def blocked(self) -> np.ndarray:
        """``~free`` (a walk's search's blocked cells)."""
        return ~self.free

    @functools.cached_property
    def unit_cost(self) -> np.ndarray:
        """Ones (a walk's search's cell costs)."""
        return np.ones(self.free.shape)

    @functools.cached_property
    def labels(self) -> np.ndarray:
        """Each cell's region (:func:`~mssr_drake.grid_search.regions`; -1 not free)."""
        return regions(self.blocked)

    @functools.cached_property
    def members(self) -> dict:
        """Region → the indices into ``cells`` of its cells: the cells a walk can reach one
        from the other (:func:`~mssr_drake.grid_search.regions`) — a walker's next point is
        one of its own region's (a pocket of the floor beside a wall, or the strip outside a
        building's walls, walks to nowhere else)."""
        if not len(self.cells):
            return {}
        region = self.labels[self.cell_index(self.cells)]
        order = np.argsort(region, kind="stable")
        cuts = np.flatnonzero(np.diff(region[order])) + 1
        return {int(region[part[0]]): part for part in np.split(order, cuts)}

    def region_cells(self, xy) -> np.ndarray:
        """The indices into ``cells`` of the region the point (2,) lies in (all of them
        where it lies on no free cell: a walker held off them)."""
        i, j = self.cell_index(xy)
        ny, nx = self.free.shape
        if not (0 <= i[0] < ny and 0 <= j[0] < nx and self.free[i[0], j[0]]):
            return np.arange(len(self.cells))
        return self.members.get(int(self.labels[i[0], j[0]]), np.arange(len(self.cells)))

    def cell_index(self, xy):
        """(i, j) of the cells the points (n, 2) lie in (not checked against the plan)."""
        xy = np.atleast_2d(np.asarray(xy, float))
        j = np.floor((xy[:, 0] - self.origin[0]) / self.resolution).astype(np.int64)
        i = np.floor((xy[:, 1] - self.origin[1]) / self.resolution).astype(np.int64)
        return i, j

    def walkable(self, xy) -> np.ndarray:
        """Whether each of the points (n, 2) lies on a free cell."""
        xy = np.ascontiguousarray(np.atleast_2d(np.asarray(xy, float)))
        return _walkable(self.free, float(self.origin[0]), float(self.origin[1]),
                         float(self.resolution), xy)


@njit(cache=True)
def _walkable(free, ox, oy, resolution, xy):
    # (compiled: each walker's step asks it, and each way round a wall it tries: numpy's
    # overhead on a few points was 60 µs a call)
    out = np.zeros(xy.shape[0], np.bool_)
    for k in range(xy.shape[0]):
        fj, fi = math.floor((xy[k, 0] - ox) / resolution), math.floor((xy[k, 1] - oy) / resolution)
        if not (0 <= fi < free.shape[0] and 0 <= fj < free.shape[1]):
            continue              # (outside, or not a number)
        out[k] = free[int(fi), int(fj)]
    return out


def floor_plan(world: World, params: PeopleParams) -> FloorPlan:
    """The world's floor plan for people of ``params``' size: the cells whose centre is not
    within a person's radius of what stands on the floor up to a person's height."""
    lo, hi = world.xy_bounds()
    res = WALK_RESOLUTION
    nx = max(1, int(math.ceil((hi[0] - lo[0]) / res)))
    ny = max(1, int(math.ceil((hi[1] - lo[1]) / res)))
    xs = lo[0] + (np.arange(nx) + 0.5) * res
    ys = lo[1] + (np.arange(ny) + 0.5) * res
    occupied = obstacle_cells(world, xs, ys, params.height)
    free = pm.walkable(occupied, res, params.radius)
    free[[0, -1], :] = free[:, [0, -1]] = False        # (the world's edge: no one walks off)
    i, j = np.nonzero(free)
    return FloorPlan(free=free, origin=np.array(lo, float), resolution=res,
                     cells=np.column_stack([xs[j], ys[i]]))


def check_people(plan: FloorPlan, params: PeopleParams, start_xy, robot_radius: float,
                 *, where: str = "people") -> None:
    """Refuses, with one line, a world with no room to walk, a route's waypoint in a wall or
    outside the world, or a route that starts on the robot's start."""
    if not (params.count or params.routes):
        return
    if len(plan.cells) < 2:
        raise ScenarioError(f"{where}: the world has no room for a person to walk "
                            f"(a {2 * params.radius:g} m wide person fits nowhere)")
    for k, route in enumerate(params.routes):
        for m, w in enumerate(route.waypoints):
            if not plan.walkable([[w.x, w.y]])[0]:
                raise ScenarioError(f"{where}.routes[{k}].waypoints[{m}] ({w.x:g}, {w.y:g}) "
                                    "is in a wall or outside the world (a person of radius "
                                    f"{params.radius:g} m cannot stand there)")
        first = route.waypoints[0]
        gap = math.hypot(first.x - start_xy[0], first.y - start_xy[1])
        if gap < robot_radius + params.radius:
            raise ScenarioError(f"{where}.routes[{k}] starts on the robot's start "
                                f"({gap:.2f} m from it)")


class PeopleInput:
    """A sensor's optional ``people`` input port, for the Walkers' output: ``people`` is
    (PeopleParams, how many) of the people walking in the world, or None (no port)."""

    def __init__(self, system: LeafSystem, people):
        self.size = None if people is None else people[0]
        self.port = (None if people is None else
                     system.DeclareVectorInputPort("people", 4 * people[1]))

    def states(self, context) -> np.ndarray | None:
        """Each person's (x, y, vx, vy) now (k, 4), or None without the port."""
        return None if self.port is None else np.asarray(self.port.Eval(context)).reshape(-1, 4)


class Walkers(LeafSystem):
    """People walking in the world (:mod:`~mssr_drake.systems.station.people_math`).

    .. pydrake_system::

        name: Walkers
        input_ports:
        - robot_pose
        output_ports:
        - people

    - ``robot_pose``: the robot's true (x, y, θ): people give way to it (unless
      ``give_way`` is false) as to each other.
    - ``people``: (x, y, vx, vy) of each person, flat (4k), at the context's time (moved
      on at its velocity from the last update).

    Each ``params.period`` an unrestricted update moves them by the social force. Their
    walks are drawn from ``seed`` (the scenario's): a run is reproduced from it.
    """

    def __init__(self, *, plan: FloorPlan, params: PeopleParams, robot_radius: float,
                 start_xy, seed: int = 0):
        LeafSystem.__init__(self)
        self.plan, self.params, self.robot_radius = plan, params, float(robot_radius)
        self.count = int(params.count) + len(params.routes)
        self.routes = [np.array([[w.x, w.y] for w in r.waypoints], float)
                       for r in params.routes]
        rng = np.random.default_rng([seed, 0x50504C])       # "PPL"
        self._state = self.DeclareAbstractState(Value(self._initial(rng, start_xy)))
        self._robot = self.DeclareVectorInputPort("robot_pose", 3)
        self.DeclareVectorOutputPort("people", BasicVector(4 * self.count), self._calc_people,
                                     prerequisites_of_calc={self.all_state_ticket(),
                                                            self.time_ticket()})
        self.DeclarePeriodicUnrestrictedUpdateEvent(params.period, 0.0, self._update)

    def num_people(self) -> int:
        return self.count

    # --- the walks

    def _initial(self, rng, start_xy) -> WalkersState:
        p, k = self.params, self.count
        position = np.zeros((k, 2))
        cells = self.plan.cells
        away = cells[np.hypot(*(cells - np.asarray(start_xy, float)[:2]).T)
                     >= p.start_clearance]
        if p.count and not len(away):
            raise ScenarioError(f"people: no free point {p.start_clearance:g} m from the "
                                "robot's start for a walker to start at")
        for n in range(p.count):
            position[n] = away[rng.integers(len(away))]
        for r, route in enumerate(self.routes):
            position[p.count + r] = route[0]
        speed = rng.uniform(p.speed_min, p.speed_max, k)
        route_index = np.concatenate([np.full(p.count, -1), np.arange(len(self.routes))])
        state = WalkersState(position=position, velocity=np.zeros((k, 2)), paths=[None] * k,
                             leg=np.zeros(k, np.int64), pause_until=np.zeros(k), speed=speed,
                             route_index=route_index.astype(np.int64),
                             route_pos=np.zeros(k, np.int64), rng=RandomStream(rng),
                             nearest=np.full(k, np.inf), nearest_time=np.zeros(k))
        for n in range(k):
            self._next_walk(state, n, 0.0)
        return state

    def _next_walk(self, s: WalkersState, n: int, now: float) -> None:
        """Person ``n``'s next walk: to its route's next waypoint, or to a random free point
        at least MIN_WALK away; a walker with nowhere to go stands a pause and tries again."""
        here = s.position[n]
        r = int(s.route_index[n])
        if r >= 0:
            route = self.routes[r]
            s.route_pos[n] = (s.route_pos[n] + 1) % len(route)
            goals = [route[s.route_pos[n]]]
        else:
            cells = self.plan.cells[self.plan.region_cells(here)]
            goals = [cells[s.rng.integers(len(cells))] for _ in range(DRAWS)]
            goals = [g for g in goals if math.hypot(*(g - here)) >= MIN_WALK] or goals[:1]
        for goal in goals:
            path = pm.plan_walk(self.plan.free, self.plan.origin, self.plan.resolution, here,
                                goal, blocked=self.plan.blocked, cost=self.plan.unit_cost)
            if path is not None:
                s.paths[n] = _frozen(path)
                s.leg[n] = 1 if len(path) > 1 else 0
                return
        s.paths[n] = _frozen(np.array([here]))
        s.leg[n] = 0
        s.pause_until[n] = now + self._pause(s)

    def _pause(self, s: WalkersState) -> float:
        return float(s.rng.uniform(self.params.pause_min, self.params.pause_max))

    def _update(self, context, state):
        # (the state to update is Drake's copy of the context's: changed in place)
        s = state.get_mutable_abstract_state(int(self._state)).get_mutable_value()
        now = context.get_time()
        dt = now - s.time
        if dt > 0 and self.count:
            self._move(s, np.asarray(self._robot.Eval(context)), now, dt)
        s.time = now

    def _move(self, s: WalkersState, robot, now: float, dt: float) -> None:
        p = self.params
        desired = np.zeros((self.count, 2))
        for n in range(self.count):
            if now < s.pause_until[n]:
                continue
            path = s.paths[n]
            leg = int(s.leg[n])
            x, y = s.position[n]
            if leg >= len(path) or (leg == len(path) - 1 and math.hypot(
                    path[-1, 0] - x, path[-1, 1] - y) < pm.ARRIVED):
                # at the walk's end: a pause, then the next walk
                s.pause_until[n] = now + self._pause(s)
                self._next_walk(s, n, now)
                s.nearest[n], s.nearest_time[n] = math.inf, now
                continue
            # (the way left along the path: a path may lead away from its end first)
            to_goal = math.hypot(path[leg, 0] - x, path[leg, 1] - y) + path[leg, 2]
            if to_goal < s.nearest[n] - STALL_PROGRESS:
                s.nearest[n], s.nearest_time[n] = to_goal, now
            elif now - s.nearest_time[n] > STALL_S:
                # held where it stands: that walk given up, the next one taken
                self._next_walk(s, n, now)
                s.nearest[n], s.nearest_time[n] = math.inf, now
                continue
            dx, dy = path[leg, 0] - x, path[leg, 1] - y
            distance = math.hypot(dx, dy)
            if distance < pm.WAYPOINT_REACHED and leg < len(path) - 1:
                leg += 1
                s.leg[n] = leg
                dx, dy = path[leg, 0] - x, path[leg, 1] - y
                distance = math.hypot(dx, dy)
            if distance > 1e-9:
                desired[n] = s.speed[n] * dx / distance, s.speed[n] * dy / distance
        # the robot, where people give way to it: as a person whose edge is the robot's
        # footprint circle and the margin, moving as it moved since the last update
        robot_velocity = ((robot[:2] - s.robot_xy) / dt if s.robot_xy is not None and dt > 0
                          else np.zeros(2))
        s.robot_xy = np.array(robot[:2], float)
        others = robot[None, :2] if p.give_way else np.zeros((0, 2))
        a = pm.social_force(s.position, s.velocity, desired, others,
                            np.repeat(robot_velocity[None], len(others), axis=0),
                            np.full(len(others), self.robot_radius + p.robot_margin - p.radius))
        paused = now < s.pause_until
        v = pm.cap_speed(s.velocity + dt * a, s.speed)
        v[paused] = 0.0
        # (centre to centre: the robot's footprint circle, the person's radius, the margin)
        keep = self.robot_radius + p.radius + p.robot_margin if p.give_way else 0.0
        if p.give_way:
            v = pm.cap_speed(pm.keep_clear_of(s.position, v, robot[:2], keep, dt, s.speed),
                             s.speed)
        moved = s.position + dt * v
        for n in np.flatnonzero(~self.plan.walkable(moved)):
            moved[n], v[n], held = self._round_the_walls(s, n, v[n], robot, keep, dt)
            if held:
                # held against a corner of the walls (the social forces pushed it off its
                # path's line, or it cut a corner of it): its path to the same point made
                # anew from where it stands
                self._replan_walk(s, n, moved[n])
        s.position, s.velocity = moved, v

    def _round_the_walls(self, s: WalkersState, n: int, v, robot, keep: float, dt: float):
        """Walker ``n``'s step when ``v`` would take it into a wall: along the wall (each axis
        alone), and near the robot round its side first (the way the step leans) or, in a
        corner, whichever way out takes it farthest from the robot; else back to the middle
        of its cell; never nearer the robot than it keeps (``keep``). (position, velocity,
        whether it is held: no step but the one back to its cell's middle, or none.)"""
        here_xy = s.position[n]
        away = here_xy - robot[:2]
        here = math.hypot(*away)
        steps = [(v[0], 0.0), (0.0, v[1])]
        if keep > 0 and 1e-9 < here < keep + s.speed[n] * dt:
            side = np.array([-away[1], away[0]]) / here * s.speed[n]
            lean = 1.0 if float(side @ v) >= 0 else -1.0
            out = s.speed[n] * np.column_stack([np.cos(ESCAPES), np.sin(ESCAPES)])
            farther = np.hypot(*(here_xy + dt * out - robot[:2]).T)
            steps = ([tuple(lean * side), tuple(-lean * side)] + steps
                     + [tuple(out[k]) for k in np.argsort(-farther)])
        centre = self.plan.centre_of(here_xy) - here_xy
        gap = math.hypot(*centre)
        back = tuple(centre / max(dt, gap / s.speed[n])) if gap > 1e-9 else None
        for step in steps + ([back] if back is not None else []):
            trial = here_xy + dt * np.array(step)
            if self.plan.walkable(trial[None])[0] and \
                    math.hypot(*(trial - robot[:2])) >= min(keep, here):
                return trial, step, step is back
        return here_xy.copy(), 0.0, True

    def _replan_walk(self, s: WalkersState, n: int, here) -> None:
        path = s.paths[n]
        if path is None or not len(path):
            return
        again = pm.plan_walk(self.plan.free, self.plan.origin, self.plan.resolution, here,
                             path[-1, :2], blocked=self.plan.blocked, cost=self.plan.unit_cost)
        if again is not None:
            s.paths[n], s.leg[n] = _frozen(again), 1 if len(again) > 1 else 0

    def _calc_people(self, context, output):
        s = self.get_state(context)
        if not self.count:
            return
        dt = context.get_time() - s.time
        now = s.position + max(dt, 0.0) * s.velocity
        output.SetFromVector(np.column_stack([now, s.velocity]).ravel())

    def get_state(self, context) -> WalkersState:
        return context.get_abstract_state(int(self._state)).get_value()
