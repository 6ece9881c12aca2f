"""The potential field (eq. 13-16) and where a sonar's range lies."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mssr_drake.scenario import NavigationParams, RobotParams
from mssr_drake.systems.navigation.potential_field_math import (
    potential_field_command,
    sonar_point_W,
)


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


def _field_after(robot_geometry, sonar_ranges, sonar_times, seconds=0.05):
    """The PotentialField alone at the origin facing +x, its goal 5 m ahead, no laser frame,
    the ring's echoes from sources: (its twist, status, obstacles) after ``seconds``."""
    from pydrake.common.value import AbstractValue
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantValueSource, ConstantVectorSource

    from mssr_drake.messages import FieldStatus, LaserScan
    from mssr_drake.systems.navigation.potential_field import PotentialField

    builder = DiagramBuilder()
    field = builder.AddSystem(PotentialField(params=NavigationParams(), robot=RobotParams(),
                                             geometry=robot_geometry, period=0.02))
    for port, value in (("pose", [0.0, 0.0, 0.0]), ("reference_pose", [5.0, 0.0, 0.0]),
                        ("sonar_ranges", sonar_ranges), ("sonar_times", sonar_times)):
        source = builder.AddSystem(ConstantVectorSource(list(value)))
        builder.Connect(source.get_output_port(), field.GetInputPort(port))
    scan = builder.AddSystem(ConstantValueSource(AbstractValue.Make(LaserScan())))
    builder.Connect(scan.get_output_port(), field.GetInputPort("scan"))
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(seconds)
    context = field.GetMyContextFromRoot(simulator.get_context())
    return (field.GetOutputPort("twist").Eval(context).tolist(),
            FieldStatus(*field.GetOutputPort("status").Eval(context)),
            field.GetOutputPort("obstacles").Eval(context))


def test_the_field_system_is_the_attraction_alone_with_nothing_in_view(robot_geometry):
    n = len(robot_geometry.sonars)
    twist, status, obstacles = _field_after(robot_geometry, np.full(n, np.nan),
                                            np.full(n, np.nan))
    expected = potential_field_command([0, 0, 0], [5.0, 0.0], np.zeros((0, 2)),
                                       NavigationParams(), RobotParams(),
                                       robot_geometry.footprint_radius)
    assert twist == pytest.approx([expected["v"], expected["omega"]])
    assert status.active == 0.0 and len(obstacles) == 0 and math.isnan(status.sonar_time)


def test_a_sonar_echo_ahead_is_an_obstacle_on_its_axis_and_the_field_turns_away(
        robot_geometry):
    """The front ranger's echo at 0.5 m: an obstacle 0.75 m ahead of the base's centre, on
    its axis, within d₀ of the body: the field is active; the other rangers' echoes
    (beyond sonar_obstacle_range, or none) are no obstacles."""
    names = list(robot_geometry.sonars)
    ranges = np.full(len(names), np.nan)
    ranges[names.index("sonar_front")] = 0.5
    ranges[names.index("sonar_left")] = 4.0                     # beyond 1.5 m: the laser's
    times = np.zeros(len(names))
    twist, status, obstacles = _field_after(robot_geometry, ranges, times)
    front_x = robot_geometry.sonars["sonar_front"][0][0]
    np.testing.assert_allclose(obstacles, [[front_x + 0.5, 0.0]], atol=1e-9)
    assert status.active == 1.0 and status.sonar_time == 0.0
    assert status.distance == pytest.approx(front_x + 0.5 - robot_geometry.footprint_radius)
    assert twist[1] != 0.0                                       # it steers round it


def test_a_walls_points_stand_still_and_a_persons_move():
    """Scene flow by nearest neighbour, normal to the surface: a wall sampled afresh 0.3 s
    later (other points of it, with noise) stands still within the noise; a person's arc,
    0.4 m nearer, moves at the person's speed toward the robot; the same echo kept (no
    newer time) has none."""
    from mssr_drake.systems.navigation.potential_field_math import point_velocities

    rng = np.random.default_rng(3)
    wall_then = np.column_stack([np.full(60, 2.0), np.linspace(-1.5, 1.5, 60)])
    wall_now = np.column_stack([np.full(60, 2.0), np.linspace(-1.5, 1.5, 60) + 0.02])
    wall_now += rng.normal(0, 0.005, wall_now.shape)
    v = point_velocities(wall_now, np.full(60, 0.3), wall_then, np.zeros(60),
                         max_speed=3.0, min_interval=0.15)
    assert np.all(np.hypot(*v.T) < 0.15)
    # seen at a grazing angle, 0.2 m apart, each point 0.1 m along from the last frame's:
    # along the wall no motion is seen (the nearest points' own would be 0.33 m/s); 0.4 m
    # apart, too sparse to tell
    grazing_then = np.column_stack([np.full(10, 0.5), np.arange(10) * 0.2])
    v = point_velocities(grazing_then + (0.0, 0.1), np.full(10, 0.3), grazing_then,
                         np.zeros(10), max_speed=3.0, min_interval=0.15)
    np.testing.assert_allclose(v, 0.0, atol=1e-12)
    v = point_velocities(2 * grazing_then + (0.0, 0.2), np.full(10, 0.3), 2 * grazing_then,
                         np.zeros(10), max_speed=3.0, min_interval=0.15)
    assert np.isnan(v).all()
    a = np.linspace(-1.0, 1.0, 15) + math.pi            # the arc of a circle facing the robot
    person_then = np.column_stack([3.0 + 0.25 * np.cos(a), 0.25 * np.sin(a)])
    person_now = person_then - (0.4, 0.0)
    v = point_velocities(person_now, np.full(15, 0.3), person_then, np.zeros(15),
                         max_speed=3.0, min_interval=0.15)
    assert np.all(v[:, 0] < -0.8) and v[7, 0] == pytest.approx(-0.4 / 0.3, rel=0.01)
    v = point_velocities(person_now, np.zeros(15), person_now, np.zeros(15), max_speed=3.0,
                         min_interval=0.15)
    assert np.isnan(v).all()                             # the same echoes: nothing to tell
    far = point_velocities(person_now + (5.0, 0.0), np.full(15, 0.3), person_then, np.zeros(15),
                           max_speed=3.0, min_interval=0.15)
    assert np.isnan(far).all()                           # too far for a walk: another surface


def test_a_walker_crossing_the_line_of_sight_is_seen_crossing_it():
    """A person 3 m ahead and 1 m to the left walking across the robot's way at 1 m/s, a
    corridor's walls beside, the laser's noise on every point: its front's normal flow alone
    sees little of the walk (most of it is along the front); each neighbourhood's rigid
    motion sees most of it at every point, and the walls still stand (issue 22: a crossing
    walker was seen coming 1.2 m off instead of 2.6)."""
    from mssr_drake.systems.navigation.potential_field_math import point_velocities

    rng = np.random.default_rng(7)
    x = np.arange(-1.0, 5.0, 0.04)
    walls = np.vstack([np.column_stack([x, np.full(len(x), 2.0)]),
                       np.column_stack([x, np.full(len(x), -2.0)])])

    def front(centre):      # the arc of a 0.25 m cylinder that the robot at (0, 0) sees
        a = np.linspace(-1.3, 1.3, 15) + math.atan2(centre[1], centre[0]) + math.pi
        return np.column_stack([centre[0] + 0.25 * np.cos(a), centre[1] + 0.25 * np.sin(a)])

    walk = np.array([0.0, -1.0])
    then = np.vstack([walls, front((3.0, 1.0))])
    now = np.vstack([walls, front(np.array([3.0, 1.0]) + 0.12 * walk)])
    then, now = (p + rng.normal(0, 0.005, p.shape) for p in (then, now))
    kw = dict(max_speed=2.0, min_interval=0.06, about=(0.0, 0.0))
    normal = point_velocities(now, np.full(len(now), 0.12), then, np.zeros(len(then)), **kw)
    rigid = point_velocities(now, np.full(len(now), 0.12), then, np.zeros(len(then)),
                             rigid_radius=0.3, **kw)
    person = slice(len(walls), None)
    assert np.nanmedian(normal[person] @ walk) < 0.6
    assert np.nanmedian(rigid[person] @ walk) > 0.7
    assert np.all(rigid[person] @ walk > 0.4)
    assert np.median(np.hypot(*(rigid[person] - walk).T)) < 0.3
    assert np.nanmax(np.hypot(*rigid[:len(walls)].T)) < 0.15


def test_rigid_motion_solves_the_aperture_problem_where_the_normals_allow():
    """Normal flows of a translation u on points whose normals span the plane give u back
    (but for the prior's shrink);
    on a straight edge (one normal) only its normal part, shrunk by the prior; fewer than
    RIGID_MIN_POINTS known neighbours, nothing."""
    from mssr_drake.systems.navigation.potential_field_math import (
        RIGID_MIN_POINTS,
        RIGID_PRIOR,
        rigid_motion,
    )

    u = np.array([0.3, -0.8])
    a = np.linspace(0.0, math.pi, 12)
    normals = np.column_stack([np.cos(a), np.sin(a)])
    points = 0.25 * normals
    v = rigid_motion(points, normals, normals @ u, np.ones(12, bool), 1.0)
    a = normals.T @ normals                 # (the prior's shrink: a tenth or so here)
    np.testing.assert_allclose(v, np.broadcast_to(np.linalg.solve(a + RIGID_PRIOR * np.eye(2),
                                                                  a @ u), v.shape), atol=1e-12)
    np.testing.assert_allclose(v, np.broadcast_to(u, v.shape), atol=0.15)
    edge = np.tile([[0.0, 1.0]], (10, 1))
    v = rigid_motion(np.column_stack([np.arange(10) * 0.02, np.zeros(10)]), edge, edge @ u,
                     np.ones(10, bool), 1.0)
    np.testing.assert_allclose(v, np.broadcast_to([0.0, u[1] * 10 / (10 + RIGID_PRIOR)],
                                                  v.shape), atol=1e-12)
    few = np.zeros(10, bool)
    few[:RIGID_MIN_POINTS - 1] = True
    assert np.isnan(rigid_motion(points[:10], normals[:10], normals[:10] @ u, few, 1.0)).all()


def test_what_comes_at_the_robot_and_what_passes_by():
    from mssr_drake.systems.navigation.potential_field_math import approach_time, time_to_reach

    centre, radius = (0.0, 0.0), 0.5
    points = np.array([[3.0, 0.0], [3.0, 0.1], [3.0, 2.0], [0.3, 0.0], [0.3, 0.0]])
    velocities = np.array([[-1.0, 0.0], [-1.0, 0.0], [-1.0, 0.0], [1.0, 0.0], [-1.0, 0.0]])
    t = time_to_reach(points, velocities, centre, radius)
    assert t[0] == pytest.approx(2.5) and t[1] == pytest.approx(3.0 - math.sqrt(0.24))
    assert t[2] == math.inf                     # passes 2 m to the side
    assert t[3] == math.inf and t[4] == 0.0     # within: leaving, or coming on
    # points moving at it: it comes in 2.5 s (the second earliest, with min_points=2); a
    # lone point, or points slower than min_speed, do not count
    assert approach_time(points[:3], velocities[:3], centre, radius, min_speed=0.3,
                         min_points=2) == pytest.approx(3.0 - math.sqrt(0.24))
    assert approach_time(points[:2], velocities[:2], centre, radius,
                         min_speed=0.3) == math.inf               # (by default three)
    assert approach_time(points[:1], velocities[:1], centre, radius, min_speed=0.3,
                         min_points=1) == pytest.approx(2.5)
    assert approach_time(points[:2], 0.2 * velocities[:2], centre, radius, min_speed=0.3,
                         min_points=2) == math.inf
    assert approach_time(points[:2], np.full((2, 2), np.nan), centre, radius, min_speed=0.3,
                         min_points=2) == math.inf


def test_a_person_who_would_pass_a_standing_robot_meets_one_that_drives_on():
    from mssr_drake.systems.navigation.potential_field_math import approach_time

    # two points of a person 3 m ahead and 1 m to the left, walking at 1 m/s across: at
    # rest the robot is passed 1 m off (more than 0.5 m); driving on at 0.5 m/s, it meets
    # the person's way
    points = np.array([[3.0, 1.0], [3.0, 1.05], [3.0, 1.1]])
    velocities = np.array([[-1.0, 0.0], [-1.0, 0.0], [-1.0, 0.0]])
    assert approach_time(points, velocities, (0.0, 0.0), 0.5, min_speed=0.3) == math.inf
    assert approach_time(points, velocities, (0.0, 0.0), 0.5, min_speed=0.3,
                         robot_velocities=[(0.0, 0.5)]) < 3.0


def test_the_frames_common_turn_is_taken_out_and_a_person_still_moves():
    """The second frame placed 1° off about the robot (a pose a little late in a turn): a
    room's walls 3 m off seem to move 0.4 m/s; with the common turn taken out they stand
    still (but at their corners), and a person's arc in the room still moves at its own
    speed."""
    from mssr_drake.systems.navigation.potential_field_math import point_velocities

    s = np.linspace(-3.0, 3.0, 121)
    walls = np.vstack([np.column_stack([np.full(121, 3.0), s]),
                       np.column_stack([s, np.full(121, 3.0)]),
                       np.column_stack([s, np.full(121, -3.0)])])
    a = np.linspace(-1.0, 1.0, 15) + math.pi
    person = np.column_stack([2.0 + 0.25 * np.cos(a), 0.25 * np.sin(a)])
    turn = math.radians(1.0)
    R = np.array([[math.cos(turn), -math.sin(turn)], [math.sin(turn), math.cos(turn)]])
    then = np.vstack([walls, person])
    now = np.vstack([walls, person - (0.15, 0.0)]) @ R.T
    times_now, times_then = np.full(len(now), 0.12), np.zeros(len(then))
    kw = dict(max_speed=3.0, min_interval=0.06)
    raw = point_velocities(now, times_now, then, times_then, **kw)
    assert np.nanmax(np.hypot(*raw[:len(walls)].T)) > 0.35
    fixed = point_velocities(now, times_now, then, times_then, about=(0.0, 0.0), **kw)
    # (but at the room's corners, where the nearest earlier points lie on two walls)
    assert np.nanpercentile(np.hypot(*fixed[:len(walls)].T), 98) < 0.05
    front = fixed[len(walls) + 7]
    assert front[0] == pytest.approx(-0.15 / 0.12, rel=0.05)


def test_a_person_walking_down_a_corridor_at_the_robot_is_not_taken_for_common_motion():
    """Walls at y = ±1 say nothing along the corridor: a person 2.5 m ahead walking at the
    robot at 1 m/s, the laser's noise on every point, keeps its speed with the common turn
    taken out, and comes at the robot as it does without."""
    from mssr_drake.systems.navigation.potential_field_math import (
        approach_time,
        point_velocities,
    )

    rng = np.random.default_rng(5)
    x = np.arange(-1.0, 4.0, 0.04)
    walls = np.vstack([np.column_stack([x, np.full(len(x), 1.0)]),
                       np.column_stack([x, np.full(len(x), -1.0)])])
    a = np.linspace(-1.0, 1.0, 15) + math.pi
    arc = np.column_stack([0.25 * np.cos(a), 0.25 * np.sin(a)])
    times, fronts = [], []
    for k in range(20):
        then = np.vstack([walls, arc + (2.5, 0.0)]) + rng.normal(0, 0.005, (len(walls) + 15, 2))
        now = np.vstack([walls, arc + (2.5 - 0.12, 0.0)]) \
            + rng.normal(0, 0.005, (len(walls) + 15, 2))
        kw = dict(max_speed=2.0, min_interval=0.06)
        v = point_velocities(now, np.full(len(now), 0.12), then, np.zeros(len(then)),
                             about=(0.0, 0.0), **kw)
        plain = point_velocities(now, np.full(len(now), 0.12), then, np.zeros(len(then)), **kw)
        np.testing.assert_allclose(v[len(walls):], plain[len(walls):], atol=0.05)
        times.append(approach_time(now, v, (0.0, 0.0), 0.47, min_speed=0.3))
        fronts.append(np.nanmedian(v[len(walls) + 5:len(walls) + 10, 0]))   # the arc's middle
    assert np.median(fronts) == pytest.approx(-1.0, abs=0.1)
    assert np.median(times) == pytest.approx((2.38 - 0.25 - 0.47) / 1.0, abs=0.2)


def test_a_walker_who_stopped_is_still_a_person_seen_from_another_side():
    """A walker seen moving from the robot's front-left, then stopped: the robot, having
    driven round to its side, sees its other flank (points up to a person's width from the
    front it saw moving) — still a person at the field's MOVER_CONFIRM (seed 3685993406 of
    the blind study: at 0.15 m the walker was no longer one, and set off into the robot's
    side 14 cm off as it passed)."""
    from mssr_drake.systems.navigation.potential_field import MOVER_CONFIRM
    from mssr_drake.systems.navigation.potential_field_math import person_gap

    radius = 0.4
    centre = np.array([0.3, 0.0]) + np.array([radius + 0.15 + 0.25, 0.0])
    a = np.linspace(-0.9, 0.9, 15) + math.pi             # its side the robot saw it by
    front = centre + 0.25 * np.column_stack([np.cos(a), np.sin(a)])
    side = np.linspace(1.6, 2.15, 7) + math.pi            # its flank, seen now from beside
    flank = centre + 0.25 * np.column_stack([np.cos(side), np.sin(side)])
    pose = (0.3 + 0.3, -0.45, math.pi / 4)               # beside it, facing across it
    assert person_gap(flank, front, pose, radius, confirm=0.15, reach=0.5) == math.inf
    assert person_gap(flank, front, pose, radius, confirm=MOVER_CONFIRM, reach=0.5) < 0.5


def test_a_person_who_walked_up_and_stopped_beside_the_robot_is_kept_off():
    """A person's arc 0.25 m off the footprint's circle, ahead and to the left, where it was
    seen walking a frame before (0.15 m back along its way): its gap; not seen moving, or
    moving elsewhere, it is no person; behind the robot's centre (driving on leaves it), or
    beyond ``reach``, it does not count."""
    from mssr_drake.systems.navigation.potential_field_math import person_gap

    radius, pose = 0.4, (0.0, 0.0, 0.0)
    centre = np.array([math.cos(0.6), math.sin(0.6)]) * (radius + 0.25 + 0.25)
    a = np.linspace(-0.8, 0.8, 15) + 0.6 + math.pi       # its side facing the robot
    arc = centre + 0.25 * np.column_stack([np.cos(a), np.sin(a)])
    walked = arc - 0.15 * np.array([math.cos(2.0), math.sin(2.0)])
    wall = np.column_stack([np.full(40, 2.0), np.linspace(-2, 2, 40)])
    points = np.vstack([arc, wall])
    gap = person_gap(points, walked, pose, radius, confirm=0.15, reach=0.3)
    assert 0.25 <= gap < 0.27
    assert person_gap(points, np.zeros((0, 2)), pose, radius, confirm=0.15,
                      reach=0.3) == math.inf                      # never seen moving
    assert person_gap(points, walked + (3.0, 0.0), pose, radius, confirm=0.15,
                      reach=0.3) == math.inf                      # what moved is elsewhere
    assert person_gap(points, walked, (0.0, 0.0, math.pi), radius, confirm=0.15,
                      reach=0.3) == math.inf                      # behind: driving on leaves it
    assert person_gap(points, walked, pose, radius, confirm=0.15,
                      reach=0.2) == math.inf                      # beyond the social distance
    assert person_gap(points[:2], walked, pose, radius, confirm=0.15,
                      reach=0.3) == math.inf                      # two points are no person


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 40), st.integers(2, 40), st.integers(0, 2 ** 32 - 1))
def test_the_nearest_two_are_the_two_least_squared_distances(n, m, seed):
    """The compiled pass finds each point's nearest and second-nearest candidate and the
    squared distance to the nearest, as sorting every pair's squared distance would."""
    from mssr_drake.systems.navigation.potential_field_math import nearest_two

    rng = np.random.default_rng(seed)
    points, candidates = rng.uniform(-3, 3, (n, 2)), rng.uniform(-3, 3, (m, 2))
    j, k, nearest = nearest_two(points, candidates)
    offsets = points[:, None, :] - candidates[None, :, :]
    d2 = np.einsum("ijk,ijk->ij", offsets, offsets)
    order = np.argsort(d2, axis=1, kind="stable")
    assert np.array_equal(j, order[:, 0]) and np.array_equal(k, order[:, 1])
    assert np.array_equal(nearest, d2[np.arange(n), order[:, 0]])


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 60), st.integers(0, 60), st.floats(0.05, 2.0), st.integers(0, 2 ** 32 - 1))
def test_the_compiled_rigid_motion_solves_each_neighbourhoods_normal_equations(n, m, radius,
                                                                                seed):
    """Each point's velocity from the compiled pass is the solution of its neighbourhood's
    2 × 2 normal equations with the prior, as numpy solves them one by one, and NaN where
    fewer than RIGID_MIN_POINTS known points lie within the radius."""
    from mssr_drake.systems.navigation.potential_field_math import (
        RIGID_MIN_POINTS,
        RIGID_PRIOR,
        rigid_motion,
    )

    rng = np.random.default_rng(seed)
    points = rng.uniform(-1, 1, (n + m, 2))
    angles = rng.uniform(-np.pi, np.pi, n + m)
    normals = np.column_stack([np.cos(angles), np.sin(angles)])
    flows = rng.normal(0, 0.5, n + m)
    known = rng.random(n + m) < 0.7
    v = rigid_motion(points, normals, flows, known, radius)
    for i, p in enumerate(points):
        near = known & (np.sum((points - p) ** 2, axis=1) <= radius * radius)
        if np.count_nonzero(near) < RIGID_MIN_POINTS:
            assert np.isnan(v[i]).all()
            continue
        nk = normals[near]
        u = np.linalg.solve(nk.T @ nk + RIGID_PRIOR * np.eye(2), nk.T @ flows[near])
        np.testing.assert_allclose(v[i], u, rtol=1e-9, atol=1e-12)


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 80), st.floats(-0.04, 0.04), st.integers(0, 2 ** 32 - 1))
def test_the_common_turn_is_a_fixed_point_of_its_reweighted_fit(n, turn, seed):
    """The compiled common turn is four rounds of the Cauchy-weighted fit with its prior,
    as numpy's sums give them, and within COMMON_TURN_MAX."""
    from mssr_drake.systems.navigation.potential_field_math import (
        COMMON_TURN_MAX,
        COMMON_TURN_PRIOR,
        COMMON_TURN_SCALE,
        _common_turn,
    )

    rng = np.random.default_rng(seed)
    lever = rng.uniform(-5, 5, n)
    flows = lever * turn + rng.normal(0, 0.01, n)
    prior = COMMON_TURN_PRIOR * float(np.median(lever * lever))
    expected = 0.0
    for _ in range(4):
        w = 1.0 / (1.0 + ((lever * expected - flows) / COMMON_TURN_SCALE) ** 2)
        expected = float(np.sum(w * lever * flows) / (np.sum(w * lever * lever) + prior))
    expected = min(max(expected, -COMMON_TURN_MAX), COMMON_TURN_MAX)
    assert abs(_common_turn(lever, flows) - expected) <= 1e-12
