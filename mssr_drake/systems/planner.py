"""The global planner: the 2D navigation map turned into the reference poses O₁, O₂, …

(§5, SPEC §8.)

The math, on numpy grids (row i is y, column j is x, as in :class:`OccupancyGrid`):

- :func:`inflate`: the cells within the robot's radius of an obstacle are
  blocked (the robot becomes a point), and those within a further margin cost
  more, so that paths keep their distance where they can;
- :func:`astar`: an 8-connected A* with the octile heuristic over those costs;
- :func:`smooth_path`: the grid path shortened to the corners that a straight
  segment free of blocked cells can join (any-angle post-processing);
- :func:`path_waypoints`: the corners as reference poses, each headed along
  the segment that reaches it, the last one the goal pose itself.

The :class:`GlobalPlanner` LeafSystem waits for the map of the start's 3D
scan, plans, feeds the controller one reference pose after another, and
replans when an obstacle the sensors see blocks the rest of the path or when
the potential field reports no progress; with no path it stops the robot and
says so.
"""

import dataclasses as dc
import heapq
import math

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import BasicVector, LeafSystem

from mssr_drake.copying import CheapCopy

SQRT2 = math.sqrt(2.0)


class PlanningError(ValueError):
    """A start or goal the planner cannot use (outside the map, inside an obstacle)."""


def disk_offsets(radius_cells: float) -> np.ndarray:
    """(k, 2) integer (di, dj) offsets within ``radius_cells`` of the origin."""
    r = int(math.floor(radius_cells))
    di, dj = np.mgrid[-r:r + 1, -r:r + 1]
    keep = di * di + dj * dj <= radius_cells * radius_cells + 1e-9
    return np.stack([di[keep], dj[keep]], axis=-1)


def dilate(mask: np.ndarray, radius_cells: float) -> np.ndarray:
    """``mask`` grown by a disk of ``radius_cells`` (cells whose centre is within it)."""
    out = mask.copy()
    ny, nx = mask.shape
    for di, dj in disk_offsets(radius_cells):
        if di == 0 and dj == 0:
            continue
        src = mask[max(0, -di):ny - max(0, di), max(0, -dj):nx - max(0, dj)]
        out[max(0, di):ny - max(0, -di), max(0, dj):nx - max(0, -dj)] |= src
    return out


def inflate(obstacles: np.ndarray, resolution: float, robot_radius: float, margin: float,
            *, margin_cost: float = 4.0):
    """(blocked, cost): cells within ``robot_radius`` of an obstacle cell are blocked; those
    within ``robot_radius + margin`` cost ``1 + margin_cost``, the rest 1 per unit length.

    A cell is blocked when its centre is closer than the radius to an obstacle
    cell's centre, with half a cell added so that an obstacle anywhere in its
    cell is covered.
    """
    radius_cells = robot_radius / resolution + 0.5
    blocked = dilate(obstacles, radius_cells)
    near = dilate(obstacles, radius_cells + margin / resolution) & ~blocked
    cost = np.ones(obstacles.shape)
    cost[near] += margin_cost
    return blocked, cost


_MOVES = [(-1, -1, SQRT2), (-1, 0, 1.0), (-1, 1, SQRT2), (0, -1, 1.0), (0, 1, 1.0),
          (1, -1, SQRT2), (1, 0, 1.0), (1, 1, SQRT2)]


def astar(blocked: np.ndarray, cost: np.ndarray, start, goal) -> list[tuple[int, int]] | None:
    """The cheapest 8-connected path of cells from ``start`` to ``goal`` (row, column), the
    step cost being its length times the mean of the two cells' costs; None if there is
    none. Diagonal steps may not cut a blocked corner."""
    ny, nx = blocked.shape
    (si, sj), (gi, gj) = (int(start[0]), int(start[1])), (int(goal[0]), int(goal[1]))
    for name, (i, j) in (("start", (si, sj)), ("goal", (gi, gj))):
        if not (0 <= i < ny and 0 <= j < nx):
            raise PlanningError(f"the {name} cell ({i}, {j}) is outside the map")
    if blocked[si, sj] or blocked[gi, gj]:
        return None
    # Flat cell indices k = i·nx + j (heap ties then break as (i, j) would), a one-cell
    # blocked border so that no move needs a bounds check, and lists, not dicts.
    W = nx + 2
    free = [False] * (W * (ny + 2))
    cost_l = [0.0] * (W * (ny + 2))
    for i, (row_b, row_c) in enumerate(zip(blocked.tolist(), cost.tolist())):
        k0 = (i + 1) * W + 1
        free[k0:k0 + nx] = [not b for b in row_b]
        cost_l[k0:k0 + nx] = row_c
    g = [math.inf] * len(free)
    parent = [-1] * len(free)
    closed = bytearray(len(free))
    moves = [(di * W + dj, di * W, dj, step) for di, dj, step in _MOVES]
    start_k, goal_k = (si + 1) * W + sj + 1, (gi + 1) * W + gj + 1
    c2 = SQRT2 - 2

    def h(k):
        di, dj = abs(k // W - gi - 1), abs(k % W - gj - 1)
        return (di + dj) + c2 * (di if di < dj else dj)

    g[start_k] = 0.0
    heap = [(h(start_k), 0.0, start_k)]
    pop, push = heapq.heappop, heapq.heappush
    while heap:
        _, gc, k = pop(heap)
        if closed[k]:
            continue
        if k == goal_k:
            path = [k]
            while parent[path[-1]] >= 0:
                path.append(parent[path[-1]])
            return [(q // W - 1, q % W - 1) for q in reversed(path)]
        closed[k] = 1
        ck = cost_l[k]
        for dk, dk_i, dk_j, step in moves:
            m = k + dk
            if not free[m] or closed[m]:
                continue
            if dk_i and dk_j and not (free[k + dk_j] and free[k + dk_i]):
                continue
            ng = gc + step * 0.5 * (ck + cost_l[m])
            if ng < g[m]:
                g[m] = ng
                parent[m] = k
                push(heap, (ng + h(m), ng, m))
    return None


def segment_free(blocked: np.ndarray, a, b) -> bool:
    """Whether the straight segment between cells ``a`` and ``b`` (row, column) crosses no
    blocked cell (sampled at a quarter cell)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    n = max(2, int(math.ceil(4 * np.max(np.abs(b - a)))) + 1)
    u = np.linspace(0.0, 1.0, n)[:, None]
    cells = np.rint(a + u * (b - a)).astype(np.int64)
    return not blocked[cells[:, 0], cells[:, 1]].any()


def smooth_path(blocked: np.ndarray, path) -> list:
    """The grid path's corners: from each kept cell, the farthest later cell that a free
    straight segment reaches."""
    if len(path) <= 2:
        return list(path)
    out = [path[0]]
    k = 0
    while k < len(path) - 1:
        far = k + 1
        for m in range(len(path) - 1, k + 1, -1):
            if segment_free(blocked, path[k], path[m]):
                far = m
                break
        out.append(path[far])
        k = far
    return out


def path_waypoints(points_xy: np.ndarray, goal_pose) -> np.ndarray:
    """(k, 3) reference poses: the corners after the start, each headed along the segment
    that reaches it; the last is ``goal_pose`` itself."""
    points_xy = np.asarray(points_xy, float)
    out = []
    for k in range(1, len(points_xy) - 1):
        d = points_xy[k] - points_xy[k - 1]
        out.append([points_xy[k, 0], points_xy[k, 1], math.atan2(d[1], d[0])])
    out.append(list(np.asarray(goal_pose, float)))
    return np.asarray(out, float).reshape(-1, 3)


def path_length(points_xy) -> float:
    points_xy = np.asarray(points_xy, float).reshape(-1, 2)
    return float(np.sum(np.hypot(*np.diff(points_xy, axis=0).T))) if len(points_xy) > 1 else 0.0


@dc.dataclass
class Plan(CheapCopy):
    """A planned path: world (x, y) corners from the start, and the reference poses."""

    points: np.ndarray = dc.field(default_factory=lambda: np.zeros((0, 2)))
    waypoints: np.ndarray = dc.field(default_factory=lambda: np.zeros((0, 3)))
    length: float = 0.0


def plan_on_grid(grid, obstacles_W, start_xy, goal_pose, *, robot_radius: float, margin: float,
                 unknown_is_free: bool = True, clear_start_radius: float = 0.0) -> Plan | None:
    """Plans from ``start_xy`` to ``goal_pose`` on an :class:`OccupancyGrid` with the sensed
    obstacle points ``obstacles_W`` (n, 2) marked too. None when no path exists.

    ``clear_start_radius`` frees the blocked cells around a blocked start (the robot may
    stand inside an inflated margin, it cannot stand inside an obstacle).
    """
    occupied = grid.occupied().copy()
    if not unknown_is_free:
        occupied |= grid.trinary() < 0
    if len(obstacles_W):
        row, col, inside = grid.cell_of(np.asarray(obstacles_W, float).reshape(-1, 2))
        occupied[row[inside], col[inside]] = True
    blocked, cost = inflate(occupied, grid.resolution, robot_radius, margin)
    srow, scol, sin = grid.cell_of(np.asarray(start_xy, float)[None])
    grow, gcol, gin = grid.cell_of(np.asarray(goal_pose, float)[None, :2])
    if not sin[0]:
        raise PlanningError(f"the start ({start_xy[0]:.2f}, {start_xy[1]:.2f}) is outside the map")
    if not gin[0]:
        raise PlanningError(f"the goal ({goal_pose[0]:.2f}, {goal_pose[1]:.2f}) is outside the map")
    start, goal = (int(srow[0]), int(scol[0])), (int(grow[0]), int(gcol[0]))
    if clear_start_radius > 0 and blocked[start] and not occupied[start]:
        near = np.zeros_like(blocked)
        near[start] = True
        near = dilate(near, clear_start_radius / grid.resolution)
        blocked = blocked & ~(near & ~dilate(occupied, 0.5))
    cells = astar(blocked, cost, start, goal)
    if cells is None:
        return None
    corners = smooth_path(blocked, cells)
    xs, ys = grid.cell_centres()
    points = np.array([[xs[j], ys[i]] for i, j in corners], float)
    points[0] = start_xy
    points[-1] = np.asarray(goal_pose, float)[:2]
    return Plan(points=points, waypoints=path_waypoints(points, goal_pose),
                length=path_length(points))


def distances_to_path(points_xy, obstacles_W) -> np.ndarray:
    """Each obstacle point's distance to the polyline ``points_xy`` (inf without a segment)."""
    obstacles_W = np.asarray(obstacles_W, float).reshape(-1, 2)
    pts = np.asarray(points_xy, float).reshape(-1, 2)
    if len(pts) < 2:
        return np.full(len(obstacles_W), np.inf)
    a, b = pts[:-1], pts[1:]
    d = b - a
    L2 = np.maximum(np.sum(d * d, axis=1), 1e-12)
    rel = obstacles_W[:, None, :] - a[None]
    u = np.clip(np.sum(rel * d[None], axis=2) / L2[None], 0.0, 1.0)
    closest = a[None] + u[..., None] * d[None]
    dist = np.hypot(*(obstacles_W[:, None, :] - closest).transpose(2, 0, 1))
    return dist.min(axis=1) if len(obstacles_W) else np.zeros(0)


def points_near_path(points_xy, obstacles_W, distance: float) -> bool:
    """Whether an obstacle point lies within ``distance`` of the polyline ``points_xy``."""
    return bool(np.any(distances_to_path(points_xy, obstacles_W) < distance))


def path_free_on_grid(grid, points_xy, *, robot_radius: float) -> bool:
    """Whether the polyline ``points_xy`` crosses no cell that the grid's obstacles,
    inflated by ``robot_radius``, block."""
    blocked = dilate(grid.occupied(), robot_radius / grid.resolution + 0.5)
    row, col, inside = grid.cell_of(np.asarray(points_xy, float).reshape(-1, 2))
    cells = np.stack([row, col], axis=-1)
    for a, b, ia, ib in zip(cells[:-1], cells[1:], inside[:-1], inside[1:]):
        if ia and ib and not segment_free(blocked, a, b):
            return False
    return True


# Planner status codes (the first entry of ``planner_status``).
WAITING, FOLLOWING, REACHED, FAILED = 0, 1, 2, 3
STATUS_NAMES = {WAITING: "waiting for the map", FOLLOWING: "following the path",
                REACHED: "at the goal", FAILED: "no path to the goal"}


@dc.dataclass
class PlannerState(CheapCopy):
    status: int = WAITING
    plan: Plan = dc.field(default_factory=Plan)
    index: int = 0                     # the current reference pose
    replans: int = 0
    reference: np.ndarray = dc.field(default_factory=lambda: np.full(3, np.nan))
    message: str = ""
    first_plan_length: float = math.nan
    first_plan_points: np.ndarray = dc.field(default_factory=lambda: np.zeros((0, 2)))
    last_replan: float = -math.inf
    stalls: int = 0        # replans on a local minimum since the last reference passed
    map_occupied: int = -1
    def remaining_path(self, pose) -> np.ndarray:
        """The path still to drive while following: the pose, then the corners after the
        current reference's predecessor (empty otherwise)."""
        if self.status != FOLLOWING or not len(self.plan.points):
            return np.zeros((0, 2))
        return np.vstack([np.asarray(pose, float)[:2], self.plan.points[self.index + 1:]])

    # the obstacle points sensed so far, kept for the plans after: rows (x, y, time last seen)
    memory: np.ndarray = dc.field(default_factory=lambda: np.zeros((0, 3)))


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
        output_ports:
        - reference_pose
        - plan
        - planner_status

    - ``navigation_map``: the projector's :class:`OccupancyGrid` (abstract).
    - ``pose``: the pose estimate (x, y, θ).
    - ``obstacles``: the sensed obstacle points (n, 2) in the world (abstract).
    - ``field_status``: the potential field's; its third entry is 1 on a local
      minimum (no progress).
    - ``controller_status``: the controller's; its first entry is at_goal.
    - ``reference_pose``: the current O_k for the controller; before a plan,
      and after a failure, the pose the robot stood at (it stays put).
    - ``plan``: the :class:`PlannerState` (path, waypoints, status, replans).
    - ``planner_status``: (status code, replans, reference index, path length).

    Until ``plan_time`` (when the start's 3D scan is in the map) the reference
    is the start position turned to face the goal (``face_goal``: the scan
    covers the half-space ahead, so it looks where the robot will go). It then
    plans, moves to the next reference pose within ``waypoint_tolerance``, and
    replans (at most every ``replan_period``) when a sensed obstacle comes
    within ``block_distance`` of the rest of the path, when the map changed
    under it, or on a local minimum; the obstacles sensed are remembered for the
    plans after. More than ``max_stalls`` local minima before the next reference
    pose is reached is a failure (no progress), as is no path.
    """

    def __init__(self, *, goal_pose, period: float, plan_time: float, robot_radius: float,
                 margin: float, waypoint_tolerance: float, replan_period: float,
                 unknown_is_free: bool = True, block_distance: float | None = None,
                 face_goal: bool = True, recent_memory: float = 10.0, max_stalls: int = 5):
        LeafSystem.__init__(self)
        self.goal = np.asarray(goal_pose, float)
        self.block_distance = robot_radius if block_distance is None else block_distance
        self.face_goal = face_goal
        self.recent_memory = recent_memory
        self.max_stalls = max_stalls
        self.plan_time, self.robot_radius, self.margin = plan_time, robot_radius, margin
        self.tolerance, self.replan_period = waypoint_tolerance, replan_period
        self.unknown_is_free = unknown_is_free
        self._map = self.DeclareAbstractInputPort("navigation_map", Value(object()))
        self._pose = self.DeclareVectorInputPort("pose", 3)
        self._obstacles = self.DeclareAbstractInputPort("obstacles", Value(np.zeros((0, 2))))
        self._field_status = self.DeclareVectorInputPort("field_status", 5)
        self._controller_status = self.DeclareVectorInputPort("controller_status", 4)
        self._state = self.DeclareAbstractState(Value(PlannerState()))
        ticket = {self.abstract_state_ticket(self._state)}
        self.DeclareVectorOutputPort("reference_pose", BasicVector(3), self._calc_reference,
                                     prerequisites_of_calc={self.abstract_state_ticket(
                                         self._state), self._pose.ticket()})
        self.DeclareStateOutputPort("plan", self._state)
        self.DeclareVectorOutputPort("planner_status", BasicVector(4), self._calc_status,
                                     prerequisites_of_calc=ticket)
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._update)

    def _get(self, context) -> PlannerState:
        return context.get_abstract_state(int(self._state)).get_value()

    def _calc_reference(self, context, out):
        reference = self._get(context).reference
        out.SetFromVector(reference if math.isfinite(reference.sum())
                          else self._pose.Eval(context))

    def _calc_status(self, context, out):
        s = self._get(context)
        out.SetFromVector([s.status, s.replans, s.index, s.plan.length])

    def _plan(self, grid, obstacles, pose) -> Plan | None:
        return plan_on_grid(grid, obstacles, pose[:2], self.goal, robot_radius=self.robot_radius,
                            margin=self.margin, unknown_is_free=self.unknown_is_free,
                            clear_start_radius=self.robot_radius + self.margin)

    def _replan(self, s: PlannerState, grid, pose, now, why: str, sensed) -> None:
        """A new plan round everything sensed; failing that, round what was sensed in the
        last ``recent_memory`` seconds (older points may be misplaced, or gone); failing
        that, round what the sensors see now. No path even then is a failure."""
        s.replans += 1
        s.last_replan = now
        recent = s.memory[s.memory[:, 2] >= now - self.recent_memory, :2]
        for points, how in ((s.memory[:, :2], ""), (recent, ", round the recent obstacles only"),
                            (sensed, ", round the obstacles in view only")):
            plan = self._plan(grid, points, pose)
            if plan is not None:
                break
        if plan is None:
            s.status = FAILED
            s.message = f"no path to the goal ({why})"
            s.reference = pose.copy()
        else:
            s.plan, s.index = plan, 0
            s.reference = plan.waypoints[0].copy()
            s.message = f"replanned: {why}{how}"

    def _update(self, context, state):
        # Drake hands the update a copy of the current state: it is changed in place.
        s = state.get_mutable_abstract_state(int(self._state)).get_mutable_value()
        pose = np.asarray(self._pose.Eval(context))
        now = context.get_time()
        if s.status == WAITING and not np.all(np.isfinite(s.reference)):
            s.reference = pose.copy()
            if self.face_goal and math.hypot(*(self.goal[:2] - pose[:2])) > 1e-6:
                s.reference[2] = math.atan2(self.goal[1] - pose[1], self.goal[0] - pose[0])
        if s.status == WAITING and now >= self.plan_time - 1e-9:
            grid = self._map.Eval(context)
            s.map_occupied = int(grid.occupied().sum())
            plan = self._plan(grid, s.memory[:, :2], pose)
            if plan is None:
                s.status, s.message = FAILED, "no path from the start to the goal on the map"
                s.reference = pose.copy()
            else:
                s.status, s.plan, s.index = FOLLOWING, plan, 0
                s.first_plan_length, s.first_plan_points = plan.length, plan.points.copy()
                s.reference = plan.waypoints[0].copy()
        elif s.status == FOLLOWING:
            last = len(s.plan.waypoints) - 1
            if s.index < last and math.hypot(*(pose[:2] - s.plan.waypoints[s.index, :2])) \
                    < self.tolerance:
                s.index += 1
                s.reference = s.plan.waypoints[s.index].copy()
                s.stalls = 0
            if s.index == last and self._controller_status.Eval(context)[0] > 0.5:
                s.status = REACHED
            if s.status == FOLLOWING and now - s.last_replan >= self.replan_period:
                sensed = np.asarray(self._obstacles.Eval(context), float).reshape(-1, 2)
                rest = np.vstack([pose[:2], s.plan.points[s.index + 1:]])
                grid = self._map.Eval(context)
                occupied = int(grid.occupied().sum())
                why = None
                if points_near_path(rest, sensed, self.block_distance):
                    why = "an obstacle sensed on the path"
                elif self._field_status.Eval(context)[2] > 0.5:
                    why = "no progress (a local minimum of the potential field)"
                    s.stalls += 1
                    if s.stalls > self.max_stalls:
                        s.status, s.reference = FAILED, pose.copy()
                        s.message = (f"no progress to the goal after {self.max_stalls} replans "
                                     "(a local minimum of the potential field)")
                        why = None
                elif occupied != s.map_occupied:
                    s.map_occupied = occupied
                    if not path_free_on_grid(grid, rest, robot_radius=self.robot_radius):
                        why = "the map changed under the path"
                if why is not None:
                    s.memory = _merge_points(s.memory, sensed, now, 0.5 * grid.resolution)
                    self._replan(s, grid, pose, now, why, sensed)


def _merge_points(memory: np.ndarray, new: np.ndarray, now: float, spacing: float) -> np.ndarray:
    """``memory`` (rows x, y, time last seen) with ``new`` points (x, y) seen at ``now``: those
    within ``spacing`` of a remembered one refresh its time, the others are added."""
    if not len(new):
        return memory
    if not len(memory):
        return np.column_stack([new, np.full(len(new), now)])
    d = np.hypot(*(new[:, None, :] - memory[None, :, :2]).transpose(2, 0, 1))
    nearest = np.argmin(d, axis=1)
    near = d[np.arange(len(new)), nearest] <= spacing
    memory = memory.copy()
    memory[nearest[near], 2] = now
    fresh = new[~near]
    if not len(fresh):
        return memory
    return np.vstack([memory, np.column_stack([fresh, np.full(len(fresh), now)])])
