"""The global planner and its math: dilation, A*, smoothing, waypoints, plans on a grid."""

import heapq
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mssr_drake.messages import OccupancyGrid
from mssr_drake.scenario import RobotParams
from mssr_drake.systems.navigation.planner_math import (
    astar,
    dilate,
    inflate,
    path_waypoints,
    plan_on_grid,
    points_near_path,
    smooth_path,
)

# --- the planner's math


def test_dilate_is_a_disk():
    mask = np.zeros((21, 21), bool)
    mask[10, 10] = True
    grown = dilate(mask, 3.0)
    i, j = np.nonzero(grown)
    assert grown.sum() == 29 and np.max(np.hypot(i - 10, j - 10)) <= 3.0


def test_astar_finds_the_shortest_way_round_a_wall():
    blocked = np.zeros((30, 30), bool)
    blocked[15, 0:25] = True             # a wall with a gap at the right end
    cost = np.ones(blocked.shape)
    path = astar(blocked, cost, (5, 5), (25, 5))
    assert path[0] == (5, 5) and path[-1] == (25, 5)
    assert all(not blocked[c] for c in path)
    assert any(j >= 25 for i, j in path if i == 15)    # through the gap
    steps = np.diff(np.array(path), axis=0)
    assert np.all(np.max(np.abs(steps), axis=1) == 1)  # 8-connected
    blocked[15, :] = True
    assert astar(blocked, cost, (5, 5), (25, 5)) is None


def test_no_diagonal_through_a_blocked_corner():
    blocked = np.zeros((3, 3), bool)
    blocked[0, 1] = blocked[1, 0] = True
    assert astar(blocked, np.ones((3, 3)), (0, 0), (1, 1)) is None


# The planner's A* as it was written in Python, before it was compiled: the reference the
# compiled one must reproduce path for path (ties broken alike).
SQRT2 = math.sqrt(2.0)
REFERENCE_MOVES = [(-1, -1, SQRT2), (-1, 0, 1.0), (-1, 1, SQRT2), (0, -1, 1.0), (0, 1, 1.0),
          (1, -1, SQRT2), (1, 0, 1.0), (1, 1, SQRT2)]


def reference_astar(blocked: np.ndarray, cost: np.ndarray,
                    start, goal) -> list[tuple[int, int]] | None:
    """The cheapest 8-connected path of cells from ``start`` to ``goal`` (row, column), the
    step cost being its length times the mean of the two cells' costs; None if there is
    none. Diagonal steps may not cut a blocked corner."""
    ny, nx = blocked.shape
    (si, sj), (gi, gj) = (int(start[0]), int(start[1])), (int(goal[0]), int(goal[1]))
    for name, (i, j) in (("start", (si, sj)), ("goal", (gi, gj))):
        if not (0 <= i < ny and 0 <= j < nx):
            raise ValueError(name)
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
    moves = [(di * W + dj, di * W, dj, step) for di, dj, step in REFERENCE_MOVES]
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


def _random_search(seed, density, sizes, *, wall=False):
    """A random map of (2 … ``sizes``) cells a side, a wall across it (with a gap or not) where
    asked half the time, costs, a start and a goal: (blocked, cost, start, goal)."""
    rng = np.random.default_rng(seed)
    ny, nx = rng.integers(*sizes, 2)
    blocked = rng.random((ny, nx)) < density
    if wall and rng.random() < 0.5:
        row = int(rng.integers(0, ny))
        blocked[row, :] = True
        if rng.random() < 0.5:
            blocked[row, int(rng.integers(0, nx))] = False
    cost = 1.0 + 4.0 * (rng.random((ny, nx)) < 0.3)
    start = tuple(int(v) for v in rng.integers(0, (ny, nx)))
    goal = tuple(int(v) for v in rng.integers(0, (ny, nx)))
    return blocked, cost, start, goal


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), density=st.floats(0.0, 0.45))
def test_the_compiled_astar_finds_the_reference_path(seed, density):
    blocked, cost, start, goal = _random_search(seed, density, (2, 40))
    assert astar(blocked, cost, start, goal) == reference_astar(blocked, cost, start, goal)


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), density=st.floats(0.0, 0.6))
def test_asking_first_whether_the_goal_is_reachable_gives_the_same_answer(seed, density):
    # (the flood from both ends, for a way expected blocked: a path where the search finds
    # one — the same path — and None where it finds none; corners cut by neither)
    blocked, cost, start, goal = _random_search(seed, density, (1, 50), wall=True)
    assert astar(blocked, cost, start, goal, check_reachable=True) \
        == astar(blocked, cost, start, goal)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), density=st.floats(0.0, 0.6))
def test_two_cells_share_a_region_where_the_search_finds_a_way_between_them(seed, density):
    from mssr_drake.grid_search import regions

    blocked, cost, start, goal = _random_search(seed, density, (1, 30), wall=True)
    labels = regions(blocked)
    assert np.all((labels < 0) == blocked)
    assert set(np.unique(labels[~blocked])) == set(range(labels.max() + 1))
    if not (blocked[start] or blocked[goal]):
        assert (labels[start] == labels[goal]) == (astar(blocked, cost, start, goal)
                                                   is not None)


def _path_cost(cost, cells):
    """A path's cost as astar counts it: each step's length times its cells' mean cost."""
    c = np.asarray([cost[i, j] for i, j in cells])
    steps = np.hypot(*np.diff(np.asarray(cells, float), axis=0).T)
    return float(np.sum(steps * 0.5 * (c[1:] + c[:-1])))


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), density=st.floats(0.0, 0.45),
       added=st.floats(0.0, 0.3))
def test_the_cost_to_the_goal_is_the_searchs_and_bounds_it_on_a_map_that_adds_to_it(
        seed, density, added):
    """cost_to_goal from a cell is the cost of the search's path from there; on a map with
    more blocked cells and costs (people on a building's walls), the search guided by it
    finds a path of the same cost as without it, or none where there is none."""
    from mssr_drake.grid_search import cost_to_goal

    blocked, cost, start, goal = _random_search(seed, density, (2, 40), wall=True)
    field = cost_to_goal(blocked, cost, goal)
    path = astar(blocked, cost, start, goal)
    if path is None:
        assert field[start] == math.inf
    else:
        assert field[start] == pytest.approx(_path_cost(cost, path), rel=1e-12, abs=1e-12)
    rng = np.random.default_rng(seed + 1)
    more = blocked | (rng.random(blocked.shape) < added)
    dearer = cost + 4.0 * (rng.random(cost.shape) < added)
    plain = astar(more, dearer, start, goal)
    guided = astar(more, dearer, start, goal, heuristic=field)
    assert (plain is None) == (guided is None)
    if plain is not None:
        assert guided[0] == start and guided[-1] == goal
        assert not any(more[i, j] for i, j in guided)
        assert _path_cost(dearer, guided) == pytest.approx(_path_cost(dearer, plain),
                                                           rel=1e-9)


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), density=st.floats(0.0, 0.45),
       added=st.floats(0.0, 0.3), opened=st.integers(1, 60))
def test_the_bound_through_cells_opened_round_the_start_guides_to_the_same_cost(
        seed, density, added, opened):
    """A start let out of a wall's blocked ring: cells the static map blocks are opened round
    it (at a dearer cost, as the escape opens them); guided by the static field bounded
    through them (_bound_through), the search finds a path of the same cost as without, or
    none where there is none — the bound never exceeds the cost still to go."""
    from mssr_drake.grid_search import cost_to_goal
    from mssr_drake.systems.navigation.planner_math import _bound_through

    blocked, cost, start, goal = _random_search(seed, density, (3, 40), wall=True)
    field = cost_to_goal(blocked, cost, goal)
    rng = np.random.default_rng(seed + 2)
    more = blocked | (rng.random(blocked.shape) < added)
    dearer = cost + 4.0 * (rng.random(cost.shape) < added)
    # the opened cells: static-blocked ones in a window round the start, some of them
    near = np.zeros(blocked.shape, bool)
    near[max(start[0] - 3, 0):start[0] + 4, max(start[1] - 3, 0):start[1] + 4] = True
    candidates = np.argwhere(near & blocked)
    if not len(candidates):
        return
    pick = candidates[rng.permutation(len(candidates))[:opened]]
    let_out = np.zeros(blocked.shape, bool)
    let_out[pick[:, 0], pick[:, 1]] = True
    more &= ~let_out
    dearer = dearer + 25.0 * let_out
    if let_out[goal]:
        return                                    # (plan_on_grid gives no bound there)
    bound = _bound_through(field, let_out, more)
    plain = astar(more, dearer, start, goal)
    guided = astar(more, dearer, start, goal, heuristic=bound)
    assert (plain is None) == (guided is None)
    if plain is not None:
        assert _path_cost(dearer, guided) == pytest.approx(_path_cost(dearer, plain),
                                                           rel=1e-9)
    # (an exact bound: never more than the cost from any cell the plain search reaches)
    exact = cost_to_goal(more, dearer, goal)
    assert np.all(bound <= exact + 1e-9)


def reference_dilate(mask, radius_cells):
    """The disk dilation as array shifts (one per offset): the compiled one's reference."""
    from mssr_drake.systems.navigation.planner_math import disk_offsets

    out = mask.copy()
    ny, nx = mask.shape
    for di, dj in disk_offsets(radius_cells):
        if abs(di) >= ny or abs(dj) >= nx:        # (off the map whatever it marks)
            continue
        src = mask[max(0, -di):ny - max(0, di), max(0, -dj):nx - max(0, dj)]
        out[max(0, di):ny - max(0, -di), max(0, dj):nx - max(0, -dj)] |= src
    return out


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), radius=st.floats(0.0, 6.0))
def test_the_compiled_dilation_is_the_reference_one(seed, radius):
    rng = np.random.default_rng(seed)
    mask = rng.random(tuple(rng.integers(1, 30, 2))) < 0.05
    np.testing.assert_array_equal(dilate(mask, radius), reference_dilate(mask, radius))


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), density=st.sampled_from([0.0, 0.002, 0.05, 0.4, 0.95]),
       radii=st.lists(st.floats(0.0, 40.0), min_size=1, max_size=3))
def test_the_distance_transform_grows_the_mask_as_the_dilation_does(seed, density, radii):
    # (the planner's inflation takes either: stamped disks where the obstacles are few, the
    # thresholded distance transform where they are many — the same cells)
    from mssr_drake.grid_search import squared_distances
    from mssr_drake.systems.navigation.planner_math import grown

    rng = np.random.default_rng(seed)
    mask = rng.random(tuple(rng.integers(1, 40, 2))) < density
    d2 = squared_distances(mask)
    for radius, either in zip(radii, grown(mask, radii)):
        reference = reference_dilate(mask, radius)
        if (math.floor(radius) + 1) ** 2 > radius * radius + 1e-9:    # (see the next test)
            np.testing.assert_array_equal(d2 <= radius * radius + 1e-9, reference)
        np.testing.assert_array_equal(either, reference)


def test_a_radius_just_short_of_a_whole_number_grows_as_the_dilation_does():
    # (0.35 m at 10 cm plus half a cell is 3.9999999999999996 cells: the disk's offsets stop
    # at 3, where the distance transform's threshold would take 4)
    from mssr_drake.systems.navigation.planner_math import grown

    rng = np.random.default_rng(5)
    mask = rng.random((60, 60)) < 0.08      # (dense enough for the distance transform)
    radii = [0.35 / 0.1 + 0.5, math.nextafter(3.0, 0.0), 0.15 / 0.1 + 0.5, 0.175 / 0.05 + 0.5]
    for radius, either in zip(radii, grown(mask, radii)):
        np.testing.assert_array_equal(either, reference_dilate(mask, radius))


def test_smoothing_keeps_the_corners_only():
    blocked = np.zeros((30, 30), bool)
    blocked[10:20, 10:20] = True
    path = astar(blocked, np.ones(blocked.shape), (5, 15), (25, 15))
    corners = smooth_path(blocked, path)
    assert corners[0] == (5, 15) and corners[-1] == (25, 15) and 3 <= len(corners) <= 4
    assert len(corners) < len(path)


def test_waypoints_head_along_their_segments_and_end_at_the_goal():
    wps = path_waypoints(np.array([[0, 0], [1, 0], [1, 2]]), [1.0, 2.0, 0.5])
    np.testing.assert_allclose(wps, [[1, 0, 0], [1, 2, 0.5]])


def test_a_goal_whose_arc_is_blocked_is_approached_along_the_path_and_turned_onto():
    points = np.array([[0.0, 0.0], [0.0, -3.0]])
    goal = [0.0, -3.0, 2.3]
    wps = path_waypoints(points, goal, arc_free=lambda pose, goal: False)
    np.testing.assert_allclose(wps, [[0.0, -3.0, -math.pi / 2], goal])
    kept = path_waypoints(points, goal, arc_free=lambda pose, goal: True)
    np.testing.assert_allclose(kept, [goal])
    # a goal headed along the last leg needs no approach pose, whatever the arc
    np.testing.assert_allclose(path_waypoints(points, [0.0, -3.0, -math.pi / 2],
                                              arc_free=lambda pose, goal: False),
                               [[0.0, -3.0, -math.pi / 2]])


def test_the_controllers_arc_ends_at_the_goal_and_swings_wide_onto_a_turned_heading():
    from mssr_drake.scenario import LyapunovControllerParams
    from mssr_drake.systems.navigation.lyapunov_math import lyapunov_path

    controller, robot = LyapunovControllerParams(), RobotParams()
    arc = lyapunov_path((0.0, 0.0, math.pi / 2), (0.0, 3.0, 0.0), controller, robot)
    assert np.hypot(*(arc[-1] - (0.0, 3.0))) < 2 * controller.position_tolerance
    assert arc[:, 0].min() < -0.5               # out to the left, to come in headed +x
    straight = lyapunov_path((0.0, 0.0, math.pi / 2), (0.0, 3.0, math.pi / 2), controller, robot)
    assert np.abs(straight[:, 0]).max() < 1e-6


def test_a_goal_facing_back_up_a_corridor_is_turned_onto_at_its_end():
    """In a 1.2 m corridor the controller's arc onto a goal headed back up it would hit the
    walls: the plan drives down the corridor to the goal and turns there. In the open, the
    arc is kept."""
    from mssr_drake.scenario import LyapunovControllerParams

    g = OccupancyGrid.empty((0.0, 0.0), 0.05, 6.0, 6.0)
    xs, _ = g.cell_centres()
    hits = np.zeros(g.shape)
    hits[:, np.abs(xs - 3.0 + 0.6) < 0.03] = 5
    hits[:, np.abs(xs - 3.0 - 0.6) < 0.03] = 5
    g.set_counts(hits=hits)
    args = dict(robot_radius=0.3, margin=0.1, controller=LyapunovControllerParams(),
                robot=RobotParams())
    plan = plan_on_grid(g, np.zeros((0, 2)), (3.0, 5.5), (3.0, 1.0, math.pi / 2), **args)
    np.testing.assert_allclose(plan.waypoints[-2], [3.0, 1.0, -math.pi / 2], atol=1e-9)
    np.testing.assert_allclose(plan.waypoints[-1], [3.0, 1.0, math.pi / 2])
    open_room = OccupancyGrid.empty((0.0, 0.0), 0.05, 6.0, 6.0)
    plan = plan_on_grid(open_room, np.zeros((0, 2)), (3.0, 5.5), (3.0, 3.0, 0.0), **args)
    np.testing.assert_allclose(plan.waypoints, [[3.0, 3.0, 0.0]])


def _room_grid(gap: bool):
    """A 6 m × 6 m room with a wall across at y = 3 (a 1.2 m gap at x ∈ [4.2, 5.4] or none)."""
    g = OccupancyGrid.empty((0.0, 0.0), 0.05, 6.0, 6.0)
    xs, ys = g.cell_centres()
    row = int(3.0 / 0.05)
    hits = np.zeros(g.shape)
    hits[row, :] = 5
    if gap:
        hits[row, (xs > 4.2) & (xs < 5.4)] = 0
    g.set_counts(hits=hits)
    return g


def test_plan_on_grid_goes_through_the_gap_and_clears_the_inflated_wall():
    plan = plan_on_grid(_room_grid(True), np.zeros((0, 2)), (1.0, 1.0), (1.0, 5.0, 0.0),
                        robot_radius=0.35, margin=0.2)
    assert plan is not None
    np.testing.assert_allclose(plan.points[0], [1, 1])
    np.testing.assert_allclose(plan.points[-1], [1, 5])
    crossing = [p for p in plan.points if abs(p[1] - 3.0) < 0.5]
    assert crossing and all(4.2 + 0.3 <= p[0] <= 5.4 - 0.3 for p in crossing)
    assert plan.length > 2 * math.hypot(4.55 - 1.0, 2.0) - 1e-9   # at least via the gap
    assert plan_on_grid(_room_grid(False), np.zeros((0, 2)), (1.0, 1.0), (1.0, 5.0, 0.0),
                        robot_radius=0.35, margin=0.2) is None
    # A sensed obstacle in the gap closes it too.
    assert plan_on_grid(_room_grid(True), np.array([[4.8, 3.0]]), (1.0, 1.0), (1.0, 5.0, 0.0),
                        robot_radius=0.35, margin=0.2) is None


def test_a_plan_is_guided_by_the_static_maps_cost_to_the_goal_where_the_map_holds_it(
        monkeypatch):
    """The goal's field on the room's static wall (goal_field) guides the search on a map
    that holds that wall (a person sensed in the gap too: the same answer, no way), a plan as
    good as without; not on a map without the wall (its bound would not hold there), nor on
    a map with no wall at all (no field)."""
    from mssr_drake.systems.navigation import planner_math

    args = dict(robot_radius=0.35, margin=0.2)
    field = planner_math.goal_field(_room_grid(True), (1.0, 5.0, 0.0), **args)
    assert field is not None and field.cost.shape == field.base.shape
    assert planner_math.goal_field(OccupancyGrid.empty((0.0, 0.0), 0.05, 6.0, 6.0),
                                   (1.0, 5.0, 0.0), **args) is None
    given = []
    search = planner_math.astar

    def recording(*a, heuristic=None, **kw):
        given.append(heuristic is not None)
        return search(*a, heuristic=heuristic, **kw)

    monkeypatch.setattr(planner_math, "astar", recording)
    start, goal = (1.0, 1.0), (1.0, 5.0, 0.0)
    guided = plan_on_grid(_room_grid(True), np.zeros((0, 2)), start, goal, field=field, **args)
    plain = plan_on_grid(_room_grid(True), np.zeros((0, 2)), start, goal, **args)
    # (a way of the same cost: here another of the many across the room, as long to 2 %)
    assert guided.length == pytest.approx(plain.length, rel=0.02)
    np.testing.assert_allclose(guided.points[[0, -1]], plain.points[[0, -1]])
    assert plan_on_grid(_room_grid(True), np.array([[4.8, 3.0]]), start, goal, field=field,
                        **args) is None
    assert given == [True, False, True]
    open_room = OccupancyGrid.empty((0.0, 0.0), 0.05, 6.0, 6.0)
    assert plan_on_grid(open_room, np.zeros((0, 2)), start, goal, field=field, **args)
    assert given[-1] is False


def test_points_near_path():
    path = np.array([[0.0, 0.0], [2.0, 0.0]])
    assert points_near_path(path, np.array([[1.0, 0.2]]), 0.3)
    assert not points_near_path(path, np.array([[1.0, 0.4], [2.5, 0.0]]), 0.3)


def test_inflate_blocks_the_radius_and_costs_the_margin():
    obstacles = np.zeros((41, 41), bool)
    obstacles[20, 20] = True
    blocked, cost = inflate(obstacles, 0.05, 0.3, 0.2)
    assert blocked[20, 26] and not blocked[20, 28]
    assert cost[20, 30] > 1 and cost[20, 40] == 1


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), density=st.sampled_from([0.0, 0.01, 0.05, 0.3]),
       added=st.integers(0, 30), lethal=st.sampled_from([None, 0.2, 0.3]))
def test_inflating_the_cells_a_static_map_lacks_is_inflating_the_whole(seed, density, added,
                                                                       lethal):
    """A building's known walls inflated once, and each plan's map (the walls, and what it
    sensed) inflated by growing only the cells it adds: the same blocked cells and costs
    as inflating the whole map — at the map's edges too."""
    from mssr_drake.systems.navigation.planner_math import inflated

    rng = np.random.default_rng(seed)
    base = rng.random((37, 45)) < density
    obstacles = base.copy()
    obstacles[rng.integers(0, 37, added), rng.integers(0, 45, added)] = True
    args = dict(lethal_radius=lethal, margin_cost=3.0)
    static = inflated(base, 0.05, 0.3, 0.2, lethal_radius=lethal)
    for got, want in zip(inflate(obstacles, 0.05, 0.3, 0.2, static=static, **args),
                         inflate(obstacles, 0.05, 0.3, 0.2, **args)):
        np.testing.assert_array_equal(got, want)
    with pytest.raises(ValueError, match="not of this map"):
        inflate(obstacles[:-1], 0.05, 0.3, 0.2, static=static, **args)
    if base.any():
        with pytest.raises(ValueError, match="static obstacles are not in this map"):
            inflate(np.zeros_like(base), 0.05, 0.3, 0.2, static=static, **args)


def test_a_start_inside_the_inflated_ring_leaves_it_without_going_deeper():
    """The robot stands 0.25 m from a wall's end (inside its 0.35 m ring); the goal lies
    round the end, the other side: the way out goes no nearer the wall than it stands (a
    straight cut round the corner would pass it within a cell), then round."""
    g = OccupancyGrid.empty((0.0, 0.0), 0.05, 6.0, 6.0)
    xs, ys = g.cell_centres()
    row = int(3.0 / 0.05)
    hits = np.zeros(g.shape)
    hits[row, xs < 3.0] = 5                                  # a wall from x = 0 to 3 at y = 3
    g.set_counts(hits=hits)
    start, goal = (3.0 + 0.25, 3.1), (1.0, 2.0, 0.0)
    plan = plan_on_grid(g, np.zeros((0, 2)), start, goal, robot_radius=0.35, margin=0.2,
                        clear_start_radius=0.55)
    assert plan is not None
    wall = np.column_stack([xs[xs < 3.0], np.full((xs < 3.0).sum(), ys[row])])
    along = np.concatenate([np.linspace(a, b, 50) for a, b in zip(plan.points[:-1],
                                                                    plan.points[1:])])
    gaps = np.min(np.hypot(*(along[:, None, :] - wall[None]).transpose(2, 0, 1)), axis=1)
    start_gap = gaps[0]
    assert np.all(gaps >= start_gap - 0.05)                  # never deeper than it stood


def test_a_door_narrower_than_the_footprint_circle_is_passed_straight_through():
    """A door 0.7 m wide on the map (a 0.9 m door as the laser draws its jambs): closed to
    the MSSR's footprint circle (0.32 m + 0.05, and half a cell) but open to its half width
    (0.22 m + 0.05), at a cost: the plan goes through it, through the middle."""
    g = OccupancyGrid.empty((0.0, 0.0), 0.05, 6.0, 6.0)
    xs, ys = g.cell_centres()
    row = int(3.0 / 0.05)
    hits = np.zeros(g.shape)
    hits[row, :] = 5
    hits[row, (xs > 2.65) & (xs < 3.35)] = 0                  # the door, x in [2.65, 3.35]
    g.set_counts(hits=hits)
    args = dict(robot_radius=0.37, margin=0.3)
    assert plan_on_grid(g, np.zeros((0, 2)), (1.0, 1.0), (1.0, 5.0, 0.0), **args) is None
    plan = plan_on_grid(g, np.zeros((0, 2)), (1.0, 1.0), (1.0, 5.0, 0.0), lethal_radius=0.27,
                        **args)
    assert plan is not None
    along = np.concatenate([np.linspace(a, b, 200) for a, b in zip(plan.points[:-1],
                                                                     plan.points[1:])])
    crossing = along[np.abs(along[:, 1] - 3.0) < 0.05]
    assert len(crossing) and np.all(np.abs(crossing[:, 0] - 3.0) < 0.08)   # near the middle


def test_a_plan_that_starts_behind_the_robot_is_faced_first():
    """The first reference pose of a new plan behind the robot (a replan after a detour):
    it turns in place to face it, rather than the controller backing into it blind."""
    from mssr_drake.messages import Plan, PlannerState
    from mssr_drake.systems.navigation.planner import GlobalPlanner

    planner = GlobalPlanner(goal_pose=[0.0, 0.0, 0.0], period=0.1, plan_time=0.0,
                            robot_radius=0.37, margin=0.3, waypoint_tolerance=0.2,
                            replan_period=1.0)
    state = PlannerState()
    state.plan = Plan(points=np.array([[0.0, 0.0], [-2.0, 0.5]]),
                      waypoints=np.array([[-2.0, 0.5, math.pi]]), length=2.06)
    reference = planner._first_reference(state, np.array([0.0, 0.0, 0.0]))
    assert state.turning
    np.testing.assert_allclose(reference, [0.0, 0.0, math.atan2(0.5, -2.0)])
    ahead = planner._first_reference(state, np.array([0.0, 0.0, 2.9]))
    assert not state.turning and np.allclose(ahead, [-2.0, 0.5, math.pi])


def test_a_sharp_corner_is_turned_in_place_before_the_next_leg():
    """At a corner whose next reference pose lies more than ``corner_turn`` off the robot's
    heading (a side door off a corridor), the robot turns in place to face it first — the
    laser looks along the leg before the body swings across it on the controller's arc
    (a walker overtaking on that side, where nothing senses, met the arc); a gentler corner,
    or the default (never), is left to the controller; a new plan's first pose too."""
    from mssr_drake.messages import Plan, PlannerState
    from mssr_drake.systems.navigation.planner import GlobalPlanner

    def planner(corner_turn=None):
        return GlobalPlanner(goal_pose=[0.0, 0.0, 0.0], period=0.1, plan_time=0.0,
                             robot_radius=0.37, margin=0.3, waypoint_tolerance=0.2,
                             replan_period=1.0,
                             **({} if corner_turn is None else {"corner_turn": corner_turn}))

    up_the_corridor = np.array([0.0, 0.0, math.pi / 2])
    for corner_turn, door, turns in ((math.radians(60), [-1.0, 0.1, math.pi], True),
                                     (math.radians(60), [-0.5, 1.0, 2.0], False),
                                     (None, [-1.0, 0.1, math.pi], False)):
        state = PlannerState(reference=np.array(door))
        planner(corner_turn)._turn_at_corner(state, up_the_corridor)
        assert state.turning == turns
        np.testing.assert_allclose(state.reference, [0.0, 0.0, math.atan2(0.1, -1.0)] if turns
                                   else door)
    state = PlannerState(reference=np.array([0.0, 0.15, math.pi]))      # (within tolerance)
    planner(math.radians(60))._turn_at_corner(state, np.zeros(3))
    assert not state.turning
    state.plan = Plan(points=np.array([[0.0, 0.0], [0.5, 1.5]]),
                      waypoints=np.array([[0.5, 1.5, 1.25]]), length=1.58)   # 71.6° off
    planner(math.radians(60))._first_reference(state, np.zeros(3))
    assert state.turning
    planner()._first_reference(state, np.zeros(3))
    assert not state.turning


def test_the_planner_turns_in_place_at_a_sharp_corner_then_drives_the_next_leg():
    """The planner's update at a corner (a side door off a corridor, 87° left): the next
    reference pose is the robot's own position facing it; turned to within TURNED, the corner
    itself. The navigation diagram's planner has the scenario's 60°."""
    from mssr_drake.messages import (
        FOLLOWING,
        ControllerStatus,
        FieldStatus,
        OccupancyGrid,
        Plan,
        PlannerState,
        SafetyStatus,
    )
    from mssr_drake.scenario import load_scenario
    from mssr_drake.systems.navigation.builder import MakeNavigation
    from mssr_drake.systems.navigation.planner import GlobalPlanner

    planner = GlobalPlanner(goal_pose=[-2.0, 1.0, math.pi], period=0.1, plan_time=0.0,
                            robot_radius=0.37, margin=0.3, waypoint_tolerance=0.2,
                            replan_period=1.0, corner_turn=math.radians(60.0))
    context = planner.CreateDefaultContext()
    planner.GetInputPort("navigation_map").FixValue(
        context, OccupancyGrid.empty((-3.0, -1.0), 0.05, 6.0, 4.0))
    planner.GetInputPort("obstacles").FixValue(context, np.zeros((0, 2)))
    planner.GetInputPort("field_status").FixValue(
        context, list(FieldStatus(0.0, math.inf, 0.0, math.nan, math.nan)))
    planner.GetInputPort("controller_status").FixValue(context, [0.0] * 4)
    planner.GetInputPort("safety_status").FixValue(
        context, list(SafetyStatus(0.0, 0.0, 0.0, 1.0)))
    assert len(ControllerStatus._fields) == 4
    waypoints = np.array([[0.0, 1.0, math.pi / 2], [-2.0, 1.0, math.pi]])
    context.SetAbstractState(0, PlannerState(
        status=FOLLOWING, plan=Plan(points=np.array([[0.0, 0.0], [0.0, 1.0], [-2.0, 1.0]]),
                                    waypoints=waypoints, length=3.0),
        reference=waypoints[0].copy(), last_replan=0.0))
    pose = planner.GetInputPort("pose")

    def update(at):
        pose.FixValue(context, at)
        planner._update(context, context.get_mutable_state())
        return context.get_abstract_state(0).get_value()

    s = update([0.0, 0.9, math.pi / 2])                   # at the corner, up the corridor
    bearing = math.atan2(0.1, -2.0)
    assert s.index == 1 and s.turning
    np.testing.assert_allclose(s.reference, [0.0, 0.9, bearing])
    s = update([0.0, 0.9, bearing - 0.5])                  # still turning
    assert s.turning
    s = update([0.0, 0.9, bearing - 0.2])                  # faced, within TURNED
    assert not s.turning and np.allclose(s.reference, waypoints[1])
    navigation = MakeNavigation(load_scenario(scenario_name="navigate"))
    assert navigation.GetSubsystemByName("planner").corner_turn == math.radians(60.0)


def test_a_robot_the_stop_zone_holds_turns_to_face_its_reference_then_replans():
    """The controller ran the robot up to a wall on its way (an arc, the field's swerve):
    held by the stop zone for stop_recovery_time, it turns in place to face its reference;
    held facing it, it replans. Short of that, or at its reference, nothing changes."""
    from mssr_drake.messages import FOLLOWING, Plan, PlannerState, SafetyStatus
    from mssr_drake.systems.navigation.planner import GlobalPlanner

    planner = GlobalPlanner(goal_pose=[0.0, -3.0, 0.0], period=0.1, plan_time=0.0,
                            robot_radius=0.37, margin=0.3, waypoint_tolerance=0.2,
                            replan_period=1.0, stop_recovery_time=2.0)
    context = planner.CreateDefaultContext()
    port = planner.GetInputPort("safety_status")
    state = PlannerState(status=FOLLOWING, reference=np.array([0.0, -3.0, 0.0]))
    state.plan = Plan(points=np.array([[0.0, 0.0], [0.0, -3.0]]),
                      waypoints=np.array([[0.0, -3.0, 0.0]]), length=3.0)
    facing_wall = np.array([0.3, 0.0, 0.0])      # the reference is 90° to its right
    port.FixValue(context, list(SafetyStatus(0.0, 0.0, 0.0, 1.0)))
    assert planner._held_by_stop_zone(state, context, facing_wall, 0.0) is None
    port.FixValue(context, list(SafetyStatus(0.0, 1.0, 0.0, 0.05)))
    assert planner._held_by_stop_zone(state, context, facing_wall, 1.0) is None
    assert planner._held_by_stop_zone(state, context, facing_wall, 2.9) is None
    assert not state.turning
    assert planner._held_by_stop_zone(state, context, facing_wall, 3.0) is None
    assert state.turning
    np.testing.assert_allclose(state.reference, [0.3, 0.0, math.atan2(-3.0, -0.3)])
    state.turning, state.reference = False, np.array([0.0, -3.0, 0.0])
    facing_it = np.array([0.0, 0.0, -math.pi / 2])
    assert planner._held_by_stop_zone(state, context, facing_it, 4.0) is None
    assert "stop zone" in planner._held_by_stop_zone(state, context, facing_it, 6.0)
    assert planner._held_by_stop_zone(state, context, np.array([0.0, -2.9, 0.0]), 9.0) is None
def _open_and_walled(y: float):
    """A 4 m × 4 m room at 5 cm, open, and the same with a wall 10 cm thick across it from y."""
    from mssr_drake.messages import OccupancyGrid

    open_grid = OccupancyGrid.empty((0.0, 0.0), 0.05, 4.0, 4.0, 1)
    walled = open_grid.copy()
    wall = np.zeros(walled.shape, int)
    row = int(round(y / 0.05))
    wall[row:row + 2, :] = 1
    walled.set_counts(hits=wall)
    return open_grid, walled


def test_a_way_blocked_is_waited_for_within_the_patience_and_the_waits_counted():
    """No path round what was sensed: with a patience, the robot stands and tries again
    (a wait counted) until a way opens (its time added) or the patience runs out (a
    failure, that wait's time added too)."""
    from mssr_drake.messages import FAILED, FOLLOWING, PlannerState
    from mssr_drake.systems.navigation.planner import GlobalPlanner

    planner = GlobalPlanner(goal_pose=[2.0, 3.2, 0.0], period=0.1, plan_time=0.0,
                            robot_radius=0.3, margin=0.1, waypoint_tolerance=0.2,
                            replan_period=1.0, patience=5.0)
    open_grid, walled = _open_and_walled(2.0)
    pose = np.array([2.0, 0.8, 0.0])
    s = PlannerState(status=FOLLOWING)
    nothing = np.zeros((0, 2))
    planner._replan(s, walled, pose, 0.0, "test", nothing)
    assert s.status == FOLLOWING and s.waits == 1 and "standing" in s.message
    # it stands where it is, turned to face the way it meant to go (the goal, no plan yet)
    assert s.turning and np.allclose(s.reference, [2.0, 0.8, math.pi / 2])
    planner._replan(s, walled, pose, 3.0, "test", nothing)
    assert s.waits == 1 and s.waited_s == 0.0
    planner._replan(s, open_grid, pose, 4.0, "test", nothing)        # the way opened
    assert s.status == FOLLOWING and s.waited_s == 4.0 and len(s.plan.points)
    planner._replan(s, walled, pose, 10.0, "test", nothing)
    assert s.waits == 2 and s.status == FOLLOWING
    planner._replan(s, walled, pose, 16.0, "test", nothing)          # past the patience
    assert s.status == FAILED and s.waited_s == 10.0
    # halfway through a wait the map is cleared round the robot, once a wait (the second
    # was not tried again before its patience ran out)
    assert s.clearings == 1


def test_a_start_with_every_way_blocked_is_stood_at_within_the_patience():
    """The first plan finds no way (people round the start in its sweep): with a patience
    the robot stands and tries again every replan_period, the map cleared round it halfway,
    and plans once a way opens; without one, the run fails at once."""
    from pydrake.systems.analysis import Simulator

    from mssr_drake.messages import (
        FAILED,
        FOLLOWING,
        WAITING,
        ControllerStatus,
        FieldStatus,
        OccupancyGrid,
    )
    from mssr_drake.systems.navigation.planner import GlobalPlanner

    grid = OccupancyGrid.empty((0.0, 0.0), 0.05, 4.0, 4.0, 1)
    wall = np.zeros(grid.shape, int)
    wall[40:42, :] = 1
    walled = grid.copy()
    walled.set_counts(hits=wall)

    def planner_on(patience, grid_now):
        planner = GlobalPlanner(goal_pose=[2.0, 3.2, 0.0], period=0.1, plan_time=0.0,
                                robot_radius=0.3, margin=0.1, waypoint_tolerance=0.2,
                                replan_period=1.0, patience=patience)
        context = planner.CreateDefaultContext()
        planner.GetInputPort("navigation_map").FixValue(context, grid_now)
        planner.GetInputPort("pose").FixValue(context, [2.0, 0.8, 0.0])
        planner.GetInputPort("obstacles").FixValue(context, np.zeros((0, 2)))
        planner.GetInputPort("field_status").FixValue(
            context, list(FieldStatus(0.0, math.inf, 0.0, math.nan, math.nan)))
        planner.GetInputPort("controller_status").FixValue(
            context, list(ControllerStatus(0.0, 0.0, math.nan, 0.0)))
        return planner, context, Simulator(planner, context)

    def state(planner, context):
        return planner.GetOutputPort("plan").Eval(context)

    planner, context, simulator = planner_on(5.0, walled)
    simulator.AdvanceTo(3.5)
    s = state(planner, context)
    assert s.status == WAITING and s.waits == 1 and "standing" in s.message
    assert s.clearings == 1                                   # (a try after 2.5 s: halfway)
    planner.GetInputPort("navigation_map").FixValue(context, grid)    # the way opens
    simulator.AdvanceTo(4.9)
    s = state(planner, context)
    assert s.status == FOLLOWING and s.waited_s >= 3.0
    planner, context, simulator = planner_on(0.0, walled)
    simulator.AdvanceTo(0.5)
    assert state(planner, context).status == FAILED           # no patience: at once
    planner, context, simulator = planner_on(5.0, walled)
    simulator.AdvanceTo(6.0)
    assert state(planner, context).status == FAILED           # past the patience


def _blocked_corridor_planner():
    """A planner whose way up a corridor is walled off (the patience long), and its update
    at a pose and time: (update, its map's port, the open map, the walled one, the safety
    status's port)."""
    from mssr_drake.messages import (
        FOLLOWING,
        ControllerStatus,
        FieldStatus,
        PlannerState,
        SafetyStatus,
    )
    from mssr_drake.systems.navigation.planner import GlobalPlanner

    planner = GlobalPlanner(goal_pose=[2.0, 3.5, 0.0], period=0.1, plan_time=0.0,
                            robot_radius=0.3, margin=0.1, waypoint_tolerance=0.1,
                            replan_period=1.0, patience=60.0)
    open_grid, walled = _open_and_walled(2.5)
    context = planner.CreateDefaultContext()
    grid = planner.GetInputPort("navigation_map")
    grid.FixValue(context, walled)
    planner.GetInputPort("obstacles").FixValue(context, np.zeros((0, 2)))
    planner.GetInputPort("field_status").FixValue(
        context, list(FieldStatus(0.0, math.inf, 0.0, math.nan, math.nan)))
    planner.GetInputPort("controller_status").FixValue(
        context, list(ControllerStatus(0.0, 0.0, math.nan, 0.0)))
    safety = planner.GetInputPort("safety_status")
    safety.FixValue(context, list(SafetyStatus(0.0, 0.0, 0.0, 1.0)))
    context.SetAbstractState(0, PlannerState(status=FOLLOWING, last_replan=-math.inf,
                                             replan_due="test"))
    pose = planner.GetInputPort("pose")

    def update(at, time):
        context.SetTime(time)
        pose.FixValue(context, at)
        planner._update(context, context.get_mutable_state())
        return context.get_abstract_state(0).get_value()

    return update, (grid, context), open_grid, walled, (safety, context)


def _up_to_the_wall(update):
    """Driven up the corridor at 0.5 m/s to 1.95 m: (the state, the time)."""
    t = 0.0
    for y in np.arange(0.5, 2.0, 0.05):
        s = update([2.0, y, math.pi / 2], t)
        t += 0.1
    return s, t


def test_a_robot_standing_at_a_blocked_way_gives_room_back_along_its_way():
    """Driven up a corridor to a wall across it (its way blocked; the patience long): once
    it has waited GIVE_ROOM_AFTER there, it turns to face the point GIVE_ROOM_M back along
    the way it came, drives there — a way found meanwhile does not turn it back — and there
    plans anew, a new wait where it finds none; it gives room once from each place it stands
    at (a walker in a door kept its distance from the robot, and the robot waited for the
    door until its patience ran out)."""
    from mssr_drake.messages import FOLLOWING
    from mssr_drake.systems.navigation.planner import GIVE_ROOM_AFTER, GIVE_ROOM_M

    update, grid, open_grid, walled, _ = _blocked_corridor_planner()
    s, t = _up_to_the_wall(update)
    stood, up = s.stood_since, [2.0, 1.95, math.pi / 2]
    while t < stood + GIVE_ROOM_AFTER - 0.2:               # standing, the way blocked
        s = update(up, t)
        t += 0.1
    assert s.no_path_since < t and not np.isfinite(s.room).any()
    while t < stood + GIVE_ROOM_AFTER + 1.1:
        s = update(up, t)
        t += 0.1
    assert "giving room" in s.message and s.turning
    np.testing.assert_allclose(s.room, [2.0, 1.95 - GIVE_ROOM_M], atol=0.051)
    assert abs(s.reference[2] + math.pi / 2) < 1e-6
    s = update([2.0, 1.95, -math.pi / 2 + 0.1], t)         # faced: on to it
    assert not s.turning and np.allclose(s.reference[:2], s.room)
    grid[0].FixValue(grid[1], open_grid)                      # a way found meanwhile
    s = update([2.0, 1.5, -math.pi / 2], t + 1.0)
    assert np.isfinite(s.room).all() and np.allclose(s.reference[:2], s.room)
    grid[0].FixValue(grid[1], walled)
    waits = s.waits
    s = update([2.0, 0.96, -math.pi / 2], t + 3.0)         # there: a plan anew
    assert not np.isfinite(s.room).any()
    s = update([2.0, 0.96, -math.pi / 2], t + 3.1)
    # none: a new wait, its patience from the start
    assert "room given" in s.message and s.waits == waits + 1
    assert s.no_path_since == pytest.approx(t + 3.0)
    for k in range(int(2 * GIVE_ROOM_AFTER * 10)):         # standing there: no second time
        s = update([2.0, 0.96, math.pi / 2], t + 3.2 + 0.1 * k)
    assert s.status == FOLLOWING and not np.isfinite(s.room).any()
    assert "giving room" not in s.message


def test_giving_room_held_by_people_on_the_way_back_is_given_up_facing_the_way():
    """Giving room, the robot stands for a person in the way back (the arbiter's give_way:
    giving way, or the social distance) for the stop zone's recovery time: it gives the
    room up and, the way still blocked, turns to face the way it meant to go — its laser on
    what blocks it, not on the way it came (a robot stood facing back until its patience
    ran out, the people in its way behind it never seen gone)."""
    from mssr_drake.messages import SafetyStatus
    from mssr_drake.systems.navigation.planner import STOP_RECOVERY_TIME

    update, _, _, _, (safety, context) = _blocked_corridor_planner()
    s, t = _up_to_the_wall(update)
    up = [2.0, 1.95, math.pi / 2]
    while not s.giving_room:
        s = update(up, t)
        t += 0.1
    back = [2.0, 1.95, -math.pi / 2 + 0.05]
    s = update(back, t)                                    # faced the room's point
    assert s.giving_room and not s.turning
    safety.FixValue(context, list(SafetyStatus(0.0, 0.0, 0.0, 1.0, 1.0)))
    for k in range(int(10 * STOP_RECOVERY_TIME) + 3):      # held there by a person
        s = update(back, t + 0.1 * (k + 1))
    assert not s.giving_room and s.turning
    assert abs(s.reference[2] - math.pi / 2) < 0.2        # facing the way it meant to go
    assert "standing, facing the way" in s.message


def _merge_by_distance_matrix(memory, new, now, spacing):
    """merge_points as it was written first: every new point against every remembered one."""
    d = np.hypot(*(new[:, None, :] - memory[None, :, :2]).transpose(2, 0, 1))
    nearest = np.argmin(d, axis=1)
    near = d[np.arange(len(new)), nearest] <= spacing
    memory = memory.copy()
    memory[nearest[near], 2] = now
    fresh = new[~near]
    return np.vstack([memory, np.column_stack([fresh, np.full(len(fresh), now)])])


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 200), st.integers(1, 150),
       st.sampled_from([0.025, 0.05, 0.1]), st.booleans())
def test_merging_sensed_points_is_the_distance_matrix_s(seed, m, n, spacing, on_a_lattice):
    """The memory's cell hash finds what the full distance matrix found: the nearest
    remembered point within the spacing (the lowest index of equally near ones) — on a
    lattice of half the spacing too, where ties and points exactly ``spacing`` away abound."""
    from mssr_drake.systems.navigation.planner_math import merge_points

    rng = np.random.default_rng(seed)
    xy = rng.uniform(-3, 3, (m + n, 2))
    if on_a_lattice:
        xy = np.round(xy / (spacing / 2)) * (spacing / 2)
    memory = np.column_stack([xy[:m], rng.uniform(0, 5, m)])
    new = xy[m:]
    np.testing.assert_array_equal(merge_points(memory, new, 9.0, spacing),
                                  _merge_by_distance_matrix(memory, new, 9.0, spacing))


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 40), st.integers(0, 12), st.integers(0, 2 ** 32 - 1))
def test_the_compiled_distances_to_a_path_are_the_nearest_segments(n, m, seed):
    """Each point's distance to the polyline, from the compiled pass, is the least of its
    distances to the segments as numpy's broadcasting finds them (a segment of no length
    its point; no segment: inf)."""
    from mssr_drake.systems.navigation.planner_math import distances_to_path

    rng = np.random.default_rng(seed)
    points, path = rng.uniform(-3, 3, (n, 2)), rng.uniform(-3, 3, (m, 2))
    if m >= 3:
        path[2] = path[1]                               # (a segment of no length)
    got = distances_to_path(path, points)
    if m < 2:
        assert np.array_equal(got, np.full(n, np.inf))
        return
    a, d = path[:-1], np.diff(path, axis=0)
    u = np.clip(np.einsum("ijk,jk->ij", points[:, None] - a[None], d)
                / np.maximum(np.sum(d * d, axis=1), 1e-12), 0.0, 1.0)
    gap = points[:, None] - (a[None] + u[..., None] * d[None])
    np.testing.assert_allclose(got, np.hypot(gap[..., 0], gap[..., 1]).min(axis=1)
                               if n else np.zeros(0), rtol=1e-12, atol=1e-12)
