"""The global planner's math: the 2D navigation map turned into the reference poses O₁, O₂, …
(§5; docs/paper.md, interpretations), plain functions on numpy grids (row i is y, column j
is x, as in :class:`~mssr_drake.messages.OccupancyGrid`):

- :func:`inflate`: the cells within the robot's radius of an obstacle are
  blocked (the robot becomes a point), and those within a further margin cost
  more, so that paths keep their distance where they can;
- :func:`astar`: an 8-connected A* with the octile heuristic over those costs;
- :func:`smooth_path`: the grid path shortened to the corners that a straight
  segment free of blocked cells can join (any-angle post-processing);
- :func:`path_waypoints`: the corners as reference poses, each headed along
  the segment that reaches it, the last one the goal pose itself.
"""

import dataclasses as dc
import math

import numpy as np
from numba import njit

from mssr_drake.grid_search import (  # noqa: F401  (the planner's names, re-exported)
    PlanningError,
    astar,
    cost_to_goal,
    dilate,
    disk_offsets,
    segment_free,
    smooth_path,
    squared_distances,
)
from mssr_drake.messages import Plan
from mssr_drake.numeric import FLOAT, as_points_xy, path_length, wrap_angle
from mssr_drake.scenario import LyapunovControllerParams, RobotParams
from mssr_drake.systems.navigation.lyapunov_math import lyapunov_path

#: The cost of a cell nearer an obstacle than the robot's footprint circle but not its
#: half width (``lethal_radius``): passable straight through (a door), dear elsewhere.
TIGHT_COST = 20.0


def blocking_radius(robot_radius: float, lethal_radius: float | None) -> float:
    """The radius within which an obstacle blocks a cell: ``robot_radius``, or the smaller
    ``lethal_radius`` (narrow passages)."""
    return robot_radius if lethal_radius is None else min(lethal_radius, robot_radius)


def inflate(obstacles: np.ndarray, resolution: float, robot_radius: float, margin: float,
            *, margin_cost: float = 4.0, lethal_radius: float | None = None,
            static: "Inflated | None" = None):
    """(blocked, cost): cells within ``robot_radius`` of an obstacle cell are blocked; those
    within ``robot_radius + margin`` cost ``1 + margin_cost``, the rest 1 per unit length.
    With ``lethal_radius`` (the robot's half width: what it needs driving straight through),
    only the cells within it are blocked, and those between it and ``robot_radius`` (the
    footprint's circle, which a turn sweeps) cost ``1 + TIGHT_COST``.

    A cell is blocked when its centre is closer than the radius to an obstacle
    cell's centre, with half a cell added so that an obstacle anywhere in its
    cell is covered.

    ``static``: the :func:`inflated` masks of obstacles that ``obstacles`` all holds (a
    building's known walls, inflated with the same radii): only the cells it adds are grown
    (a disk grown round a set of cells is the union of the disks round each), the same
    result.
    """
    return inflated(obstacles, resolution, robot_radius, margin, lethal_radius=lethal_radius,
                    static=static).blocked_and_cost(margin_cost)


@njit(cache=True)
def _costs(circle, blocked, near, margin_cost, tight_cost):
    # 1 a cell; 1 + margin_cost in the margin (near, not in the circle); 1 + tight_cost in
    # the circle but not blocked (in one pass: the masks' boolean indexing took 1.3 ms of a
    # building's plan)
    out = np.ones(circle.shape)
    for i in range(circle.shape[0]):
        for j in range(circle.shape[1]):
            if circle[i, j]:
                if not blocked[i, j]:
                    out[i, j] += tight_cost
            elif near[i, j]:
                out[i, j] += margin_cost
    return out


@dc.dataclass(frozen=True)
class Inflated:
    """:func:`inflated`'s masks of ``obstacles``: the footprint's circle, [the lethal
    radius's, with narrow passages,] and the margin's, each ``obstacles`` grown by a disk."""
    obstacles: np.ndarray
    masks: tuple

    @property
    def blocked(self) -> np.ndarray:
        """The cells these obstacles block (:func:`inflate`'s)."""
        return self.masks[1] if len(self.masks) == 3 else self.masks[0]

    def blocked_and_cost(self, margin_cost: float = 4.0):
        """:func:`inflate`'s (blocked, cost) of these masks."""
        return self.blocked, _costs(self.masks[0], self.blocked, self.masks[-1],
                                    float(margin_cost), TIGHT_COST)


def inflated(obstacles: np.ndarray, resolution: float, robot_radius: float, margin: float,
             *, lethal_radius: float | None = None,
             static: Inflated | None = None) -> Inflated:
    """The grown masks :func:`inflate` makes its blocked cells and costs of (``static``: see
    there)."""
    radius_cells = robot_radius / resolution + 0.5
    lethal = blocking_radius(robot_radius, lethal_radius)
    radii = ((radius_cells, radius_cells + margin / resolution) if lethal == robot_radius else
             (radius_cells, lethal / resolution + 0.5, radius_cells + margin / resolution))
    obstacles = np.ascontiguousarray(obstacles, bool)
    if static is None:
        return Inflated(obstacles, tuple(grown(obstacles, radii)))
    if static.obstacles.shape != obstacles.shape or len(static.masks) != len(radii):
        raise ValueError(f"inflated: the static masks ({len(static.masks)} of "
                         f"{static.obstacles.shape}) are not of this map ({len(radii)} of "
                         f"{obstacles.shape})")
    rows, cols, missing = _added(obstacles, static.obstacles)
    if missing:
        raise ValueError(f"inflated: {missing} of the static obstacles are not in this map")
    masks = tuple(m.copy() for m in static.masks)
    for mask, radius in zip(masks, radii):       # (a few cells: each one's disk stamped)
        _stamp(mask, rows, cols, disk_offsets(radius))
    return Inflated(obstacles, masks)


@njit(cache=True)
def _added(obstacles, static):
    # the cells (rows, cols) of ``obstacles`` not in ``static`` (np.nonzero of the two's
    # difference took 1.1 ms on a building's map), and how many of ``static`` it lacks
    ny, nx = obstacles.shape
    rows, cols = [], []
    missing = 0
    for i in range(ny):
        for j in range(nx):
            if obstacles[i, j] and not static[i, j]:
                rows.append(i)
                cols.append(j)
            elif static[i, j] and not obstacles[i, j]:
                missing += 1
    return np.array(rows, np.int64), np.array(cols, np.int64), missing


@njit(cache=True)
def _stamp(mask, rows, cols, offsets):
    # the disk of ``offsets`` round each cell (rows[k], cols[k]) marked in ``mask``
    ny, nx = mask.shape
    for k in range(rows.shape[0]):
        for m in range(offsets.shape[0]):
            a, b = rows[k] + offsets[m, 0], cols[k] + offsets[m, 1]
            if 0 <= a < ny and 0 <= b < nx:
                mask[a, b] = True


#: Stamping a disk round each obstacle cell costs about this share of a pass over every cell
#: of the map (measured: 1.3 ns an offset against 10 ns a cell): :func:`grown` takes the
#: distance transform where the obstacles are denser than that over the disks' areas.
STAMP_COST = 0.13


def grown(obstacles: np.ndarray, radii) -> list[np.ndarray]:
    """``obstacles`` grown by a disk of each of ``radii`` [cells] (:func:`dilate`'s masks, to
    the cell): by stamping the disks where the obstacles are few (a map the robot is
    drawing), else by thresholding one distance transform (:func:`squared_distances`: a
    building's known map, its walls 5 % of the cells, grew in 40 ms, now 5). (A radius just
    short of a whole number n is stamped either way: :func:`disk_offsets` stops at n − 1,
    where its test's 1e-9 would let a threshold take n — 0.35 m at 10 cm and half a cell is
    3.9999999999999996 cells.)"""
    obstacles = np.ascontiguousarray(obstacles, bool)
    stamps = np.count_nonzero(obstacles) * sum(math.pi * r * r for r in radii)
    if stamps * STAMP_COST <= obstacles.size:
        return [dilate(obstacles, r) for r in radii]
    d2 = squared_distances(obstacles)
    return [dilate(obstacles, r) if (math.floor(r) + 1) ** 2 <= r * r + 1e-9
            else d2 <= r * r + 1e-9 for r in radii]


def path_waypoints(points_xy: np.ndarray, goal_pose, arc_free=None) -> np.ndarray:
    """(k, 3) reference poses: the corners after the start, each headed along the segment
    that reaches it; the last is ``goal_pose`` itself.

    ``arc_free(pose, goal_pose)``, where given, says whether the pose controller's own arc
    from the last corner (headed along the last segment) onto the goal heading keeps clear;
    where it does not, the goal's position headed along the last segment comes first, and
    the robot turns onto the goal heading there (a goal facing back up a corridor would
    otherwise be approached on an arc as wide as the leg is long)."""
    points_xy = np.asarray(points_xy, float)
    goal_pose = np.asarray(goal_pose, float)
    out = []
    for k in range(1, len(points_xy) - 1):
        d = points_xy[k] - points_xy[k - 1]
        out.append([points_xy[k, 0], points_xy[k, 1], math.atan2(d[1], d[0])])
    if arc_free is not None and len(points_xy) >= 2:
        d = points_xy[-1] - points_xy[-2]
        heading = math.atan2(d[1], d[0])
        if math.hypot(*d) > 0 and abs(wrap_angle(goal_pose[2] - heading, FLOAT)) > 1e-3 \
                and not arc_free((*points_xy[-2], heading), goal_pose):
            out.append([goal_pose[0], goal_pose[1], heading])
    out.append(list(goal_pose))
    return np.asarray(out, float).reshape(-1, 3)


@dc.dataclass(frozen=True)
class GoalField:
    """The cost to the goal cell ``goal`` from every cell (:func:`cost_to_goal`) of a static
    map, its occupied cells ``base`` (a building's known walls, which every map the robot
    draws on holds): :func:`plan_on_grid`'s exact lower bound of the cost still to go; and
    ``inflated``, the base's :func:`inflated` masks (a plan grows only the cells its map
    adds)."""
    goal: tuple
    cost: np.ndarray
    inflated: Inflated

    @property
    def base(self) -> np.ndarray:
        return self.inflated.obstacles


def goal_field(grid, goal_pose, *, robot_radius: float, margin: float,
               lethal_radius: float | None = None) -> GoalField | None:
    """The :class:`GoalField` of ``goal_pose`` on ``grid``'s occupied cells (its unknown ones
    taken for free: a lower bound on any map), inflated as :func:`plan_on_grid` inflates;
    None where the grid has no occupied cell (the straight-line bound is as good) or the
    goal lies outside it."""
    base = grid.occupied().copy()
    row, col, inside = grid.cell_of(np.asarray(goal_pose, float)[None, :2])
    if not base.any() or not inside[0]:
        return None
    masks = inflated(base, grid.resolution, robot_radius, margin, lethal_radius=lethal_radius)
    goal = (int(row[0]), int(col[0]))
    return GoalField(goal=goal, cost=cost_to_goal(*masks.blocked_and_cost(), goal),
                     inflated=masks)


def plan_on_grid(grid, obstacles_W, start_xy, goal_pose, *, robot_radius: float, margin: float,
                 unknown_is_free: bool = True, clear_start_radius: float = 0.0,
                 lethal_radius: float | None = None,
                 controller: LyapunovControllerParams | None = None,
                 robot: RobotParams | None = None, expect_blocked: bool = False,
                 field: GoalField | None = None, arcs: dict | None = None) -> Plan | None:
    """Plans from ``start_xy`` to ``goal_pose`` on an :class:`OccupancyGrid` with the sensed
    obstacle points ``obstacles_W`` (n, 2) marked too. None when no path exists.
    ``lethal_radius``: see :func:`inflate` (narrow passages). With the ``controller`` and the
    ``robot``, the goal is approached along the path and turned onto in place where the
    controller's arc onto it would cross a blocked cell (:func:`path_waypoints`).

    ``clear_start_radius`` frees the blocked cells around a blocked start (the robot may
    stand inside an inflated margin, it cannot stand inside an obstacle).
    ``expect_blocked``: the caller expects no path (a way it found blocked): whether there is
    one is asked first, cheaply (:func:`astar`'s ``check_reachable``; the same plan or None).
    ``field``: the goal's :class:`GoalField` on a static map (:func:`goal_field` of the same
    goal, robot and margins), the search's heuristic where this map holds all of its occupied
    cells — the same plan's cost, found visiting fewer cells (a path of equal cost may be
    another). ``arcs``: a dict to keep the controller's arc onto the goal in, where the plan
    asked for it (by :func:`arc_key`: a caller that checks the same arc again).
    """
    occupied = grid.occupied().copy()
    if not unknown_is_free:
        occupied |= grid.trinary() < 0
    if len(obstacles_W):
        row, col, inside = grid.cell_of(np.asarray(obstacles_W, float).reshape(-1, 2))
        occupied[row[inside], col[inside]] = True
    # (the field's static map: where this one holds all its walls, the A*'s bound and the
    # inflation's part that does not change)
    static = (field is not None and field.base.shape == occupied.shape
              and not np.any(field.base & ~occupied))
    blocked, cost = inflate(occupied, grid.resolution, robot_radius, margin,
                            lethal_radius=lethal_radius,
                            static=field.inflated if static else None)
    srow, scol, sin = grid.cell_of(np.asarray(start_xy, float)[None])
    grow, gcol, gin = grid.cell_of(np.asarray(goal_pose, float)[None, :2])
    if not sin[0]:
        raise PlanningError(f"the start ({start_xy[0]:.2f}, {start_xy[1]:.2f}) is outside the map")
    if not gin[0]:
        raise PlanningError(f"the goal ({goal_pose[0]:.2f}, {goal_pose[1]:.2f}) is outside the map")
    start, goal = (int(srow[0]), int(scol[0])), (int(grow[0]), int(gcol[0]))
    smoothing = blocked
    if clear_start_radius > 0 and blocked[start] and not occupied[start]:
        blocked, cost, smoothing = _escape(
            occupied, blocked, cost, start, grid.resolution,
            blocking_radius(robot_radius, lethal_radius), clear_start_radius)
    heuristic = None
    if static and field.goal == goal:
        # (the field bounds the cost still to go where this map only adds to its own; round
        # a start let out of a wall's blocked ring, whose cells the field holds blocked,
        # :func:`_bound_through` bounds the ways through the cells opened)
        opened = None if smoothing is blocked else field.inflated.blocked & ~blocked
        heuristic = (field.cost if opened is None or not opened.any() else None if opened[goal]
                     else _bound_through(field.cost, opened, blocked))
    cells = astar(blocked, cost, start, goal, check_reachable=expect_blocked,
                  heuristic=heuristic)
    if cells is None:
        return None
    corners = smooth_path(smoothing, cells)
    xs, ys = grid.cell_centres()
    points = np.array([[xs[j], ys[i]] for i, j in corners], float)
    points[0] = start_xy
    points[-1] = np.asarray(goal_pose, float)[:2]
    arc_free = (None if controller is None or robot is None
                else _arc_free_on(grid, blocked, path_length(points), controller, robot, arcs))
    return Plan(points=points, waypoints=path_waypoints(points, goal_pose, arc_free),
                length=path_length(points))


def _bound_through(field: np.ndarray, opened: np.ndarray, blocked: np.ndarray) -> np.ndarray:
    """:func:`plan_on_grid`'s bound of the cost still to go on a map that adds to the static
    one but for the ``opened`` cells (a wall's blocked ring round the start, let out): a way
    that avoids them costs no less than ``field``; one through them leaves them last onto a
    free cell beside them (e: its last move that touches them, a corner of a diagonal one
    too), whence its moves are the static map's: it costs no less than the octile distance
    to the bounding box of the cells opened and those beside them plus the least ``field``
    of such an e (each step costs at least its length). The least of the two is admissible
    (not always consistent: :func:`astar` opens a cell again where it finds it cheaper). Not
    for a goal among the cells opened (a way may end there)."""
    rows, cols = np.nonzero(opened)
    ny, nx = opened.shape
    i0, i1 = max(int(rows.min()) - 1, 0), min(int(rows.max()) + 1, ny - 1)
    j0, j1 = max(int(cols.min()) - 1, 0), min(int(cols.max()) + 1, nx - 1)
    window = opened[i0:i1 + 1, j0:j1 + 1]
    beside = dilate(window, 1.5) & ~window & ~blocked[i0:i1 + 1, j0:j1 + 1]
    exit_cost = float(field[i0:i1 + 1, j0:j1 + 1][beside].min()) if beside.any() else math.inf
    return _least_of_bounds(field, i0, i1, j0, j1, exit_cost)


@njit(cache=True)
def _least_of_bounds(field, i0, i1, j0, j1, exit_cost):
    out = np.empty(field.shape)
    c2 = math.sqrt(2.0) - 1.0
    for i in range(field.shape[0]):
        di = max(i0 - i, 0, i - i1)
        for j in range(field.shape[1]):
            dj = max(j0 - j, 0, j - j1)
            through = max(di, dj) + c2 * min(di, dj) + exit_cost
            out[i, j] = min(field[i, j], through)
    return out


def controller_arc(pose, goal, controller, robot, length: float) -> np.ndarray:
    """The (k, 2) positions the pose controller drives through from ``pose`` onto ``goal``
    (:func:`lyapunov_path`), given time for a plan of ``length`` [m] at 4 times its
    slowest (the arc is longer than the straight leg) and 10 s more."""
    return lyapunov_path(pose, goal, controller, robot,
                         max_time=4 * length / robot.max_linear_speed + 10)


def arc_key(pose, goal, length: float) -> tuple:
    """The key of :func:`controller_arc`'s arc from ``pose`` onto ``goal`` for a plan of
    ``length`` in :func:`plan_on_grid`'s ``arcs``."""
    return (*map(float, pose), *map(float, goal), float(length))


def _arc_free_on(grid, blocked, length: float, controller, robot, arcs: dict | None):
    """``arc_free(pose, goal)`` for :func:`path_waypoints`: whether the controller's arc
    from ``pose`` to ``goal`` stays on the map and off its ``blocked`` cells (kept in
    ``arcs``, by :func:`arc_key`, where given)."""
    def arc_free(pose, goal) -> bool:
        arc = controller_arc(pose, goal, controller, robot, length)
        if arcs is not None:
            arcs[arc_key(pose, goal, length)] = arc
        row, col, inside = grid.cell_of(arc)
        return bool(inside.all() and not blocked[row[inside], col[inside]].any())
    return arc_free


#: The cost of each cell's step deeper into an obstacle's blocked ring, for a start that
#: stands in one (a multiple of the step's length): the way out is the one that goes least
#: deep, away from the obstacle, not the shortest toward the goal.
ESCAPE_COST = 25.0


def _escape(occupied, blocked, cost, start, resolution, robot_radius, clear_radius):
    """``blocked``, ``cost`` and the grid for smoothing, for a ``start`` inside an
    obstacle's blocked ring (the robot may stand within its inflated margin, not in it):
    the blocked cells within ``clear_radius`` of the start, but those touching an obstacle,
    are opened at a cost that grows with their depth in the ring (how many one-cell rings
    of the robot's radius round the obstacles hold them), so that the path leaves the ring
    the way that goes least deep; the smoothing may not cut through cells deeper than the
    start's (a straight segment back toward the obstacle)."""
    ny, nx = occupied.shape
    radius_cells = robot_radius / resolution + 0.5
    reach = int(math.ceil(clear_radius / resolution + radius_cells)) + 1
    i0, i1 = max(start[0] - reach, 0), min(start[0] + reach + 1, ny)
    j0, j1 = max(start[1] - reach, 0), min(start[1] + reach + 1, nx)
    window = occupied[i0:i1, j0:j1]
    depth = np.zeros(window.shape)
    for r in np.arange(radius_cells, 0.0, -1.0):          # the rings, outermost first
        depth += dilate(window, r)
    near = np.zeros(window.shape, bool)
    near[start[0] - i0, start[1] - j0] = True
    opened = dilate(near, clear_radius / resolution) & blocked[i0:i1, j0:j1] \
        & ~dilate(window, 0.5)
    blocked, cost, smoothing = blocked.copy(), cost.copy(), blocked.copy()
    blocked[i0:i1, j0:j1] &= ~opened
    cost[i0:i1, j0:j1] += np.where(opened, ESCAPE_COST * depth, 0.0)
    deeper = opened & (depth > depth[start[0] - i0, start[1] - j0])
    smoothing[i0:i1, j0:j1] = blocked[i0:i1, j0:j1] | deeper
    return blocked, cost, smoothing


def distances_to_path(points_xy, obstacles_W) -> np.ndarray:
    """Each obstacle point's distance to the polyline ``points_xy`` (inf without a segment;
    a non-finite point is at inf, a segment with a non-finite end is left out)."""
    obstacles = as_points_xy(obstacles_W)
    path = as_points_xy(points_xy)
    if len(path) < 2:
        return np.full(len(obstacles), np.inf)
    return _distances_to_path(obstacles, path)


@njit(cache=True)
def _distances_to_path(points, path):
    # each point against each segment in one compiled pass (the n × m × 2 arrays of numpy's
    # broadcasting took most of the field's path check)
    out = np.full(points.shape[0], np.inf)
    for s in range(path.shape[0] - 1):
        ax, ay = path[s, 0], path[s, 1]
        dx, dy = path[s + 1, 0] - ax, path[s + 1, 1] - ay
        L2 = max(dx * dx + dy * dy, 1e-12)
        for i in range(points.shape[0]):
            rx, ry = points[i, 0] - ax, points[i, 1] - ay
            u = min(max((rx * dx + ry * dy) / L2, 0.0), 1.0)
            d = math.hypot(points[i, 0] - (ax + u * dx), points[i, 1] - (ay + u * dy))
            if d < out[i]:
                out[i] = d
    return out


def points_near_path(points_xy, obstacles_W, distance: float) -> bool:
    """Whether an obstacle point lies within ``distance`` of the polyline ``points_xy``."""
    return bool(np.any(distances_to_path(points_xy, obstacles_W) < distance))


def path_free_on_grid(grid, points_xy, *, robot_radius: float) -> bool:
    """Whether the polyline ``points_xy`` crosses no cell that the grid's obstacles,
    inflated by ``robot_radius``, block: each cell :func:`segment_free` samples on a segment
    between two cells on the map checked for an obstacle within the disk of
    :func:`dilate` — the cells the path visits, not the whole map."""
    row, col, inside = grid.cell_of(np.asarray(points_xy, float).reshape(-1, 2))
    cells = np.stack([row, col], axis=-1).astype(np.int64)
    return _polyline_clear(np.ascontiguousarray(grid.occupied()), cells, inside,
                           disk_offsets(robot_radius / grid.resolution + 0.5))


@njit(cache=True)
def _polyline_clear(occupied, cells, inside, offsets):
    ny, nx = occupied.shape
    for k in range(cells.shape[0] - 1):
        if not (inside[k] and inside[k + 1]):
            continue
        a0, a1 = float(cells[k, 0]), float(cells[k, 1])
        b0, b1 = float(cells[k + 1, 0]), float(cells[k + 1, 1])
        n = max(2, int(math.ceil(4 * max(abs(b0 - a0), abs(b1 - a1)))) + 1)
        step = 1.0 / (n - 1)            # (the samples of _segment_free)
        for i in range(n):
            u = 1.0 if i == n - 1 else i * step
            ci = int(np.rint(a0 + u * (b0 - a0)))
            cj = int(np.rint(a1 + u * (b1 - a1)))
            for m in range(offsets.shape[0]):
                r, c = ci + offsets[m, 0], cj + offsets[m, 1]
                if 0 <= r < ny and 0 <= c < nx and occupied[r, c]:
                    return False
    return True


@njit(cache=True)
def _nearest_within(memory, new, spacing):
    """For each ``new`` point, the index of the nearest ``memory`` point within ``spacing``
    (the lowest index of equally near ones), or −1: the memory hashed into cells of side
    ``spacing``, each new point's 3 × 3 cells searched — O(N + M log M), not O(N M)."""
    m = memory.shape[0]
    cx = np.floor(memory[:, 0] / spacing).astype(np.int64)
    cy = np.floor(memory[:, 1] / spacing).astype(np.int64)
    base = cy.max() - cy.min() + 3
    keys = (cx - cx.min() + 1) * base + (cy - cy.min() + 1)
    order = np.argsort(keys, kind="mergesort")           # (stable: lower indices first)
    sorted_keys = keys[order]
    out = np.full(new.shape[0], -1, np.int64)
    for i in range(new.shape[0]):
        x, y = new[i, 0], new[i, 1]
        qx = int(math.floor(x / spacing)) - cx.min() + 1
        qy = int(math.floor(y / spacing)) - cy.min() + 1
        best, best_d = -1, math.inf
        for ax in range(qx - 1, qx + 2):
            for ay in range(qy - 1, qy + 2):
                if ax < 0 or ay < 0 or ay >= base:
                    continue
                key = ax * base + ay
                k = np.searchsorted(sorted_keys, key)
                while k < m and sorted_keys[k] == key:
                    j = order[k]
                    d = math.hypot(x - memory[j, 0], y - memory[j, 1])
                    if d < best_d or (d == best_d and j < best):
                        best, best_d = j, d
                    k += 1
        if best_d <= spacing:
            out[i] = best
    return out


def merge_points(memory: np.ndarray, new: np.ndarray, now: float, spacing: float) -> np.ndarray:
    """``memory`` (rows x, y, time last seen) with ``new`` points (x, y) seen at ``now``: those
    within ``spacing`` of a remembered one refresh its time, the others are added."""
    if not len(new):
        return memory
    if not len(memory):
        return np.column_stack([new, np.full(len(new), now)])
    nearest = _nearest_within(np.ascontiguousarray(memory[:, :2], np.float64),
                              np.ascontiguousarray(new, np.float64), float(spacing))
    near = nearest >= 0
    memory = memory.copy()
    memory[nearest[near], 2] = now
    fresh = new[~near]
    if not len(fresh):
        return memory
    return np.vstack([memory, np.column_stack([fresh, np.full(len(fresh), now)])])
