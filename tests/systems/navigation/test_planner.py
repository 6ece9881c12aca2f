import heapq
import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mssr_drake.cli import main
from mssr_drake.messages import OccupancyGrid
from mssr_drake.raycast import BOX, HALFSPACE, Primitives, surface_normals
from mssr_drake.scenario import NavigationParams, RobotParams, SonarParams, load_scenario
from mssr_drake.systems.navigation.planner_math import (
    astar,
    dilate,
    inflate,
    path_waypoints,
    plan_on_grid,
    points_near_path,
    smooth_path,
)
from mssr_drake.systems.navigation.potential_field_math import (
    potential_field_command,
    sonar_point_W,
)
from mssr_drake.systems.navigation.safety_math import free_distance_ahead, limit_twist
from mssr_drake.systems.station.sonar_math import cone_directions, obstacles_for_sonar, sonar_range


def _box(center, half, yaw=0.0):
    c, s = math.cos(yaw), math.sin(yaw)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    return BOX, R, np.asarray(center, float), np.asarray(half, float)


def _prims(*items):
    kinds, Rs, ps, hs = zip(*items)
    return Primitives(list(kinds), list(Rs), list(ps), list(hs))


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


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), density=st.floats(0.0, 0.45))
def test_the_compiled_astar_finds_the_reference_path(seed, density):
    rng = np.random.default_rng(seed)
    ny, nx = rng.integers(2, 40, 2)
    blocked = rng.random((ny, nx)) < density
    cost = 1.0 + 4.0 * (rng.random((ny, nx)) < 0.3)
    start = tuple(int(v) for v in rng.integers(0, (ny, nx)))
    goal = tuple(int(v) for v in rng.integers(0, (ny, nx)))
    assert astar(blocked, cost, start, goal) == reference_astar(blocked, cost, start, goal)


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


# --- the potential field (eq. 13–16)


def test_attraction_alone_is_eq_13_14_saturated():
    p = NavigationParams()
    robot = RobotParams()
    cmd = potential_field_command([0, 0, 0], [0.03, 0.0], np.zeros((0, 2)), p, robot, 0.3)
    assert not cmd["active"] and cmd["v"] == pytest.approx(10 * 0.03) and cmd["omega"] == 0
    cmd = potential_field_command([0, 0, 0], [0.0, 5.0], np.zeros((0, 2)), p, robot, 0.3)
    assert cmd["omega"] == robot.max_angular_speed     # −k_att (0 − 90°), saturated
    assert cmd["v"] == pytest.approx(0.0, abs=1e-12)   # turned 90° away: cos(error) = 0


def test_repulsion_steers_60_degrees_away_from_the_obstacle_side():
    p = NavigationParams()
    robot = RobotParams(max_angular_speed=100.0)
    body = 0.3
    # Goal straight ahead; an obstacle 0.5 m from the body, 20° to the right.
    obstacle = np.array([[0.8 * math.cos(-0.35), 0.8 * math.sin(-0.35)]])
    cmd = potential_field_command([0, 0, 0], [5.0, 0.0], obstacle, p, robot, body)
    assert cmd["active"] and cmd["distance"] == pytest.approx(0.5)
    assert cmd["omega"] == pytest.approx(10 * math.radians(60))    # θ_obs = θ_g + 60° (left)
    left = obstacle * [1, -1]
    cmd = potential_field_command([0, 0, 0], [5.0, 0.0], left, p, robot, body)
    assert cmd["omega"] == pytest.approx(-10 * math.radians(60))
    # Eq. 15 slows the robot only once V_rep comes near V_att (eq. 13 is unbounded).
    near = np.array([[0.3 + 0.12, 0.0]])
    cmd = potential_field_command([0, 0, 0], [1.0, 0.0], near, p, robot, body)
    v_rep = 0.5 * 10 * (1 / 0.12 - 1 / 0.7) / 0.12**2
    assert v_rep > 10 * 1.0 and cmd["v"] == 0.0
    # Beyond the goal: not in the way; at the goal (atan2 of nothing): nothing to avoid.
    assert not potential_field_command([0, 0, 0], [0.3, 0.0], obstacle, p, robot, body)["active"]
    assert not potential_field_command([0, 0, 0], [0.0, 0.0], obstacle, p, robot, body)["active"]
    # Behind the robot (outside ±60°): no repulsion.
    behind = np.array([[-0.5, 0.0]])
    assert not potential_field_command([0, 0, 0], [5.0, 0.0], behind, p, robot, body)["active"]
    # Turned 60° right of the goal, an edge between (left of the heading, right of the
    # goal direction): the side is the goal direction's, so the field turns it left, away
    # — the heading's side would hold it at -60°, into the edge (a building's desk corner).
    edge = np.column_stack([np.linspace(0.3, 1.0, 8), np.full(8, -0.4)])
    cmd = potential_field_command([0, 0, math.radians(-60)], [3.0, 0.0], edge, p, robot, body)
    assert cmd["active"] and cmd["omega"] == pytest.approx(10 * math.radians(120))


def test_sonar_points_along_the_axis():
    pt = sonar_point_W(1.0, (1.0, 2.0, math.pi / 2), (0.2, 0.0), 0.0)
    np.testing.assert_allclose(pt, [1.0, 2.0 + 0.2 + 1.0], atol=1e-12)
    side = sonar_point_W(0.5, (0.0, 0.0, 0.0), (0.0, 0.1), math.pi / 2)   # a left ranger
    np.testing.assert_allclose(side, [0.0, 0.6], atol=1e-12)
    assert all(math.isnan(v) for v in sonar_point_W(math.nan, (1.0, 2.0, 0.0), (0.2, 0.0), 0.0))
    assert all(math.isnan(v) for v in sonar_point_W(1.0, (math.nan, 2.0, 0.0), (0.2, 0.0), 0.0))


# --- the sonar ring


def test_sonar_ranges_a_wall_ahead_and_misses_an_oblique_one():
    params = SonarParams(noise_std=0.0)
    wall = _prims(_box([2.0, 0.0, 1.0], [0.05, 3.0, 1.0]))
    d = cone_directions(params)
    r = sonar_range(wall, np.array([0.0, 0.0, 0.22]), d, params, np.ones(len(d)))
    assert r == pytest.approx(1.95, abs=0.011)
    # The same wall turned 70°: every ray meets it past the critical incidence.
    oblique = _prims(_box([2.0, 0.0, 1.0], [0.05, 3.0, 1.0], yaw=math.radians(70)))
    d0 = cone_directions(SonarParams(cone_half_angle_deg=5.0, rays_azimuth=3))
    p5 = SonarParams(cone_half_angle_deg=5.0, rays_azimuth=3, noise_std=0.0)
    assert math.isnan(sonar_range(oblique, np.zeros(3) + [0, 0, 0.22], d0, p5, np.ones(len(d0))))
    lucky = sonar_range(oblique, np.zeros(3) + [0, 0, 0.22], d0, p5, np.zeros(len(d0)))
    assert math.isfinite(lucky)      # an echo by chance (uniform < oblique_echo_probability)


def test_sonar_does_not_range_the_ground():
    ground = _prims((HALFSPACE, np.eye(3), np.zeros(3), np.zeros(3)),
                    _box([0, 0, -0.05], [10, 10, 0.05]), _box([3, 0, 0.5], [0.1, 0.1, 0.5]))
    seen = obstacles_for_sonar(ground)
    assert len(seen) == 1 and seen.p_WG[0, 0] == 3


def test_surface_normals_of_a_box():
    prims = _prims(_box([0, 0, 0], [1, 2, 3]))
    n = surface_normals(prims, [0, 0, -1], np.array([[1.0, 0.5, 0.2], [0.2, -2.0, 1.0],
                                                     [9, 9, 9]]))
    np.testing.assert_allclose(n, [[1, 0, 0], [0, -1, 0], [0, 0, 0]], atol=1e-12)


# --- safety


def test_free_distance_ahead_and_limits():
    pts = np.array([[1.0, 0.1], [0.8, 0.6], [-1.0, 0.0]])
    assert free_distance_ahead([0, 0, 0], pts, half_width=0.3, front=0.3) == pytest.approx(0.7)
    assert free_distance_ahead([0, 0, math.pi], pts, half_width=0.3, front=0.3) == \
        pytest.approx(0.7)
    beside = np.array([[0.05, 0.1]])     # within the body's length: not ahead of its front
    assert free_distance_ahead([0, 0, 0], beside, half_width=0.3, front=0.3) == math.inf
    p = NavigationParams(max_linear_acceleration=0.5, max_angular_acceleration=2.0)
    v, w = limit_twist(5.0, -5.0, (0.0, 0.0), 0.02, p, RobotParams())
    assert v == pytest.approx(0.01) and w == pytest.approx(-0.04)


# --- the experiments and the command


@pytest.fixture(scope="module")
def fig13(tmp_path_factory):
    out = tmp_path_factory.mktemp("fig13")
    code = main(["experiment", "fig13", "--out", str(out)])
    return out, code


def test_fig13_runs(fig13):
    out, code = fig13
    summary = json.loads((out / "summary.json").read_text())
    runs = {r["name"]: r for r in summary["runs"]}
    assert set(runs) == {"arch", "arch+obstacle", "arch_2d_only"}
    for name in ("arch", "arch+obstacle"):
        r = runs[name]
        assert r["reached_goal"] and r["collisions"] == 0, name
        assert r["min_clearance_m"] > 0.1 and r["time_s"] > 10 and r["path_length_m"] > 7
        # round the gate: the crossbar is in the 3D scan's map
        log = np.genfromtxt(out / name.replace("+", "_") / "log.csv", delimiter=",", names=True)
        crossing = np.abs(log["y"] - 3.5) < 0.2
        assert np.all(np.abs(log["x"][crossing]) > 0.95), name
    assert code == 0
    # 2D only: the map shows the gate open, and the first plan heads through it.
    r = runs["arch_2d_only"]
    assert r["planned_length_m"] == pytest.approx(7.0, abs=0.05)
    first = np.array(r["first_plan"])
    at_gate = np.interp(3.5, first[:, 1], first[:, 0])
    assert abs(at_gate) < 0.6
    assert r["collisions"] > 0 and r["min_clearance_geometry"] == "arch_gate::crossbar"
    for name in ("arch", "arch+obstacle"):
        first = np.array(runs[name]["first_plan"])
        assert abs(np.interp(3.5, first[:, 1], first[:, 0])) > 0.95, name
    assert (out / "fig13.png").read_bytes().startswith(b"\x89PNG")
    html = (out / "arch_obstacle" / "replay.html").read_text()
    assert "<html" in html.lower() and "meshcat" in html.lower()


def test_navigate_refuses_a_start_inside_an_obstacle(tmp_path, capsys):
    code = main(["navigate", "--start", "0.9,3.5,0", "--out", str(tmp_path)])
    assert code == 2 and "inside 'arch_gate::" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())             # a refused start leaves no result files


def test_navigate_refuses_a_start_without_room_to_turn(tmp_path, capsys):
    code = main(["navigate", "--start", "2.2,1,90", "--out", str(tmp_path)])
    assert code == 2 and "no room to turn in place" in capsys.readouterr().err


def test_navigate_refuses_a_goal_outside_the_world(tmp_path, capsys):
    code = main(["navigate", "--goal", "0,20,0", "--out", str(tmp_path)])
    assert code == 2 and "outside the world" in capsys.readouterr().err


def test_navigate_reports_an_unreachable_goal(tmp_path, capsys):
    """A goal behind a wall across the corridor: the planner finds no path, the run ends
    early, and the summary says why."""
    world = tmp_path / "closed.sdf"
    world.write_text("""<?xml version="1.0"?>
<sdf version="1.9"><world name="closed">
  <model name="floor"><static>true</static><link name="l">
    <collision name="floor"><pose>0 3 -0.05 0 0 0</pose><geometry><box><size>6 10 0.1</size></box></geometry></collision></link></model>
  <model name="walls"><static>true</static><link name="l">
    <collision name="south"><pose>0 -1.5 1 0 0 0</pose><geometry><box><size>5 0.1 2</size></box></geometry></collision>
    <collision name="north"><pose>0 7.5 1 0 0 0</pose><geometry><box><size>5 0.1 2</size></box></geometry></collision>
    <collision name="west"><pose>-2.5 3 1 0 0 0</pose><geometry><box><size>0.1 9 2</size></box></geometry></collision>
    <collision name="east"><pose>2.5 3 1 0 0 0</pose><geometry><box><size>0.1 9 2</size></box></geometry></collision>
    <collision name="across"><pose>0 3 1 0 0 0</pose><geometry><box><size>5 0.1 2</size></box></geometry></collision>
  </link></model>
</world></sdf>""")  # noqa: E501
    code = main(["navigate", "--world", str(world), "--start", "0,0,90", "--goal", "0,6,90",
                 "--out", str(tmp_path / "out"), "--set", "simulation_duration: 60.0"])
    assert code == 1
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["reached_goal"] is False and summary["planner"] == "no path to the goal"
    assert "no path" in summary["failure"] and summary["time_s"] < 50   # ended early
    assert summary["collisions"] == 0


def test_navigation_scenario_loads_with_its_keys():
    s = load_scenario(scenario_name="navigate")
    assert s.navigation.enabled and s.navigation.d_0 == 0.7 and s.navigation.k_att == 10


def test_the_route_clock_follows_the_plans():
    from mssr_drake.diagram import RouteClock

    scenario = load_scenario(scenario_name="navigate")   # continuous scanner, sweep from 3 s
    clock = RouteClock(scenario)
    sweep_end = scenario.scanner.sweep_start_time + scenario.scanner.sweep_duration
    assert clock.deadline == sweep_end + 20.0
    assert not clock.update(10.0, 0, math.nan)     # no plan yet
    assert not clock.update(13.0, 0, 10.0)         # a 10 m plan at 13 s: 3 · 10 / 0.5 + 20
    assert clock.deadline == pytest.approx(13.0 + 60.0 + 20.0)
    clock.update(20.0, 1, 2.0)                     # a short replan: the limit stays
    assert clock.deadline == pytest.approx(93.0)
    clock.update(60.0, 2, 12.0)                    # a long detour: more time
    assert clock.deadline == pytest.approx(60.0 + 72.0 + 20.0)
    assert clock.update(152.5, 2, 12.0) and clock.expired


def test_a_run_out_of_route_time_is_reported_as_such(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["navigate", "--out", str(out), "--set",
                 "navigation: {route_time_factor: 0.5, route_time_slack: 1.0}"])
    run = json.loads((out / "summary.json").read_text())
    assert code != 2 and not run["reached_goal"]
    # planned at the end of the start's sweep (13 s): 0.5 × the plan / 0.5 m/s + 1 s, or
    # later if a replan needed more
    assert run["time_limit_s"] >= 13.0 + run["planned_length_m"] + 1.0 - 0.3
    assert run["time_limit_s"] < 13.0 + 2 * run["planned_length_m"]
    assert run["time_s"] == pytest.approx(run["time_limit_s"], abs=0.1)
    assert "the route's time" in run["failure"] and "the route's time" in capsys.readouterr().err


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


def test_the_turn_guard_keeps_the_corners_off_what_a_turn_sweeps():
    """A post 5 cm ahead of the front face, left of the axis (within the corners' circle):
    turning right (clockwise) sweeps the front-left corner across it within the time to
    stop, turning left does not; beside a wall 2 cm
    off the side, either turn swings a corner into it; driving straight along it sweeps
    nothing; a point the body is already nearer than the margin to, and leaves, is no bar."""
    from mssr_drake.systems.navigation.safety_math import body_distances, turn_sweeps_into

    body = dict(front=0.28, rear=-0.25, half_width=0.22)
    assert body_distances(np.array([[0.0, 0.0], [0.38, 0.0], [0.0, -0.3]]), **body) == \
        pytest.approx([-0.22, 0.10, 0.08])
    post = np.array([[0.345 * math.cos(0.3), 0.345 * math.sin(0.3)]])        # 5 cm ahead
    guard = dict(horizon=0.4, margin=0.01, **body)
    assert turn_sweeps_into([0, 0, 0], post, 0.0, -1.5, **guard)              # clockwise
    assert not turn_sweeps_into([0, 0, 0], post, 0.0, 1.5, **guard)
    wall = np.column_stack([np.linspace(-1, 1, 201), np.full(201, 0.24)])
    assert turn_sweeps_into([0, 0, 0], wall, 0.0, 1.5, **guard)
    assert turn_sweeps_into([0, 0, 0], wall, 0.0, -1.5, **guard)
    assert not turn_sweeps_into([0, 0, 0], wall, 0.3, 0.0, **guard)
    # the same, the robot elsewhere and turned: the guard works in the world frame
    pose = [2.0, -1.0, 0.7]
    c, s = math.cos(0.7), math.sin(0.7)
    post_W = np.array([[2.0 + c * post[0, 0] - s * post[0, 1],
                        -1.0 + s * post[0, 0] + c * post[0, 1]]])
    assert turn_sweeps_into(pose, post_W, 0.0, -1.5, **guard)
    assert not turn_sweeps_into(pose, post_W, 0.0, 1.5, **guard)
    touching = np.array([[0.2, 0.225]])      # 5 mm off the left side, near its front corner
    assert not turn_sweeps_into([0, 0, 0], touching, 0.0, -1.5, **guard)   # turning away
    assert turn_sweeps_into([0, 0, 0], touching, 0.0, 1.5, **guard)        # into it


def test_a_pinned_robot_backs_out_the_way_it_came():
    """A wall 5 cm ahead of the front (the stop zone) and one 2 cm off the left side (the turn
    barred both ways): after PIN_TIME the arbiter backs the robot out BACKUP_DISTANCE, slowly,
    and then lets the command through again."""
    from pydrake.systems.analysis import Simulator

    from mssr_drake.messages import FieldStatus
    from mssr_drake.systems.navigation.safety import (
        BACKUP_DISTANCE,
        BACKUP_SPEED,
        PIN_TIME,
        SafetyArbiter,
    )
    from mssr_drake.world import load_robot_geometry

    geometry = load_robot_geometry()
    arbiter = SafetyArbiter(params=NavigationParams(), robot=RobotParams(), geometry=geometry,
                            period=0.02)
    context = arbiter.CreateDefaultContext()
    arbiter.GetInputPort("controller_twist").FixValue(context, [0.3, 0.8])
    arbiter.GetInputPort("field_twist").FixValue(context, [0.0, 0.0])
    arbiter.GetInputPort("field_status").FixValue(
        context, list(FieldStatus(0.0, math.inf, 0.0, math.nan, math.nan)))
    arbiter.GetInputPort("pose").FixValue(context, [0.0, 0.0, 0.0])
    ys = np.linspace(-0.6, 0.6, 121)
    xs = np.linspace(-0.6, 0.6, 121)
    walls = np.vstack([np.column_stack([np.full(121, geometry.front + 0.05), ys]),
                       np.column_stack([xs, np.full(121, geometry.half_width + 0.02)])])
    arbiter.GetInputPort("obstacles").FixValue(context, walls)
    simulator = Simulator(arbiter, context)
    twist = arbiter.GetOutputPort("twist_command")
    simulator.AdvanceTo(PIN_TIME - 0.1)
    assert twist.Eval(context).tolist() == [0.0, 0.0]            # held: no way on, no turn
    simulator.AdvanceTo(PIN_TIME + 0.5)
    assert twist.Eval(context)[0] == pytest.approx(-BACKUP_SPEED) and twist.Eval(context)[1] == 0
    simulator.AdvanceTo(PIN_TIME + BACKUP_DISTANCE / BACKUP_SPEED + 0.2)
    assert twist.Eval(context)[0] >= 0.0                          # backed out: done


def test_the_free_distance_follows_the_arc_the_robot_turns_on():
    from mssr_drake.systems.navigation.safety_math import free_distance_along_arc

    wall = np.column_stack([np.linspace(0.0, 3.0, 301), np.full(301, 1.0)])   # y = 1, left
    body = dict(half_width=0.22, front=0.278)
    assert free_distance_ahead([0, 0, 0], wall, **body) == math.inf   # not straight ahead
    left = free_distance_along_arc([0, 0, 0], wall, curvature=1.0, **body)
    # a 1 m turn to the left meets the wall (level with the turn's centre) after a quarter
    # turn, less the body's front
    assert left == pytest.approx(math.pi / 2 - 0.278)
    assert free_distance_along_arc([0, 0, 0], wall, curvature=-1.0, **body) == math.inf
    ahead = np.array([[2.0, 0.0]])
    assert free_distance_along_arc([0, 0, 0], ahead, curvature=1e-4, **body) == \
        pytest.approx(2.0 - 0.278)
