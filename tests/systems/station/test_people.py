"""People walking in the simulated building: the casting against them, their social force,
the walkers system, what the sensors see of them, the map forgetting them, the run's counts
and the bad input (docs/people.md)."""

import dataclasses as dc
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from mssr_drake.messages import OccupancyGrid
from mssr_drake.scenario import PeopleParams, PersonRoute, Point2d, ScenarioError, load_scenario
from mssr_drake.systems.station import people_math as pm
from mssr_drake.systems.station.people import FloorPlan, Walkers, check_people, floor_plan
from mssr_drake.world import load_world, resolve_world_path


def _march(origin, direction, centres, radius, height, step=1e-4, reach=6.0):
    """The first point along the ray inside a cylinder, by marching (the reference)."""
    t = np.arange(0.0, reach, step)
    p = np.asarray(origin)[None] + t[:, None] * np.asarray(direction)[None]
    inside = np.zeros(len(t), bool)
    for c in centres:
        inside |= (np.hypot(p[:, 0] - c[0], p[:, 1] - c[1]) <= radius) & (p[:, 2] >= 0) \
            & (p[:, 2] <= height)
    k = np.flatnonzero(inside)
    return t[k[0]] if len(k) else math.inf


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_a_ray_meets_the_nearest_person_where_marching_finds_it(seed):
    rng = np.random.default_rng(seed)
    centres = rng.uniform(-2, 2, (3, 2))
    origin = np.array([*rng.uniform(-3, 3, 2), rng.uniform(0.1, 2.2)])
    if np.any(np.hypot(*(centres - origin[:2]).T) <= 0.3):
        return                                        # (a ray from inside a person: below)
    a, e = rng.uniform(-math.pi, math.pi), rng.uniform(-0.6, 0.6)
    d = np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])
    r, who, normal = pm.cast_people(origin, d[None], centres, 0.3, 1.7)
    expected = _march(origin, d, centres, 0.3, 1.7)
    if math.isinf(expected):
        assert math.isinf(r[0]) and who[0] == -1
    else:
        assert r[0] == pytest.approx(expected, abs=2e-4)
        hit = origin + r[0] * d
        if hit[2] < 1.7 - 1e-6:                        # on the side: the normal is radial
            radial = hit[:2] - centres[who[0]]
            np.testing.assert_allclose(normal[0, :2], radial / np.linalg.norm(radial),
                                       atol=1e-6)


def test_each_beam_meets_the_person_where_it_was_at_the_beams_time():
    # one person walking +x at 1 m/s; beams along +y from x = 0, 0.5 and 1 at times 0, 0.5, 1
    state = np.array([0.0, 2.0, 1.0, 0.0])
    times = np.array([0.0, 0.5, 1.0])
    centres = pm.people_at(state, times, 0.0)
    origins = np.array([[0.0, 0, 1], [0.5, 0, 1], [2.0, 0, 1]])
    r, who, _ = pm.cast_people(origins, np.tile([0.0, 1.0, 0.0], (3, 1)), centres, 0.25, 1.7)
    np.testing.assert_allclose(r[:2], [1.75, 1.75])
    assert math.isinf(r[2]) and who[2] == -1          # it had gone by at x = 1 when x = 2 looked


def test_the_social_force_takes_up_the_desired_velocity_and_pushes_people_apart():
    a = pm.social_force([[0.0, 0.0]], [[0.0, 0.0]], [[1.0, 0.0]])
    np.testing.assert_allclose(a, [[1.0 / pm.RELAXATION_TIME, 0.0]])
    # two people face to face, 1 m apart, standing: each pushed away from the other by
    # factor·exp(−d/B), B = γ (D is e alone), along the line (θ = 0: no turn)
    a = pm.social_force([[0.0, 0.0], [1.0, 0.0]], np.zeros((2, 2)), np.zeros((2, 2)))
    push = pm.INTERACTION_FACTOR * math.exp(-1.0 / pm.INTERACTION_GAMMA)
    np.testing.assert_allclose(a, [[-push, 0.0], [push, 0.0]], atol=1e-12)
    # two walking towards each other, a little to one side: each turns away to its side
    # (Moussaïd et al. 2009: the side step that the plain repulsion lacks)
    v = [[1.0, 0.0], [-1.0, 0.0]]
    a = pm.social_force([[0.0, 0.0], [2.0, 0.1]], v, v)
    assert a[0, 1] < 0 < a[1, 1] and a[0, 0] < 0 < a[1, 0]
    # by the worked formula for the first: D = λ(v_j − v_i) + e
    e = np.array([-2.0, -0.1]) / math.hypot(2.0, 0.1)
    D = pm.INTERACTION_LAMBDA * np.array([-2.0, 0.0]) + e
    tt, B = D / np.linalg.norm(D), pm.INTERACTION_GAMMA * np.linalg.norm(D)
    th = math.remainder(math.atan2(tt[1], tt[0]) - math.atan2(e[1], e[0]), 2 * math.pi)
    d = math.hypot(2.0, 0.1)
    f = math.exp(-d / B) * (math.exp(-(pm.INTERACTION_N_PRIME * B * th) ** 2) * tt
                            - np.sign(th) * math.exp(-(pm.INTERACTION_N * B * th) ** 2)
                            * np.array([-tt[1], tt[0]]))
    np.testing.assert_allclose(a[0], pm.INTERACTION_FACTOR * f, rtol=1e-12)
    # the robot too, where people give way to it: reached its offset nearer
    a = pm.social_force([[0.0, 0.0]], [[0.0, 0.0]], [[0.0, 0.0]], [[0.0, 1.0]], [[0.0, 0.0]],
                        [0.5])
    np.testing.assert_allclose(a, [[0.0, -pm.INTERACTION_FACTOR
                                     * math.exp(-0.5 / pm.INTERACTION_GAMMA)]], atol=1e-12)


def _walk(params, seconds=20.0, seed=0, robot=(0.0, 0.0, 0.0)):
    world = load_world(resolve_world_path("lab"))
    plan = floor_plan(world, params)
    builder = DiagramBuilder()
    walkers = builder.AddSystem(Walkers(plan=plan, params=params, robot_radius=0.3,
                                        start_xy=robot[:2], seed=seed))
    pose = builder.AddSystem(ConstantVectorSource(np.asarray(robot, float)))
    builder.Connect(pose.get_output_port(), walkers.GetInputPort("robot_pose"))
    diagram = builder.Build()
    sim = Simulator(diagram)
    track = []
    for t in np.arange(0.0, seconds, 0.5):
        sim.AdvanceTo(t)
        ctx = walkers.GetMyContextFromRoot(sim.get_context())
        track.append(np.asarray(walkers.GetOutputPort("people").Eval(ctx)).reshape(-1, 4))
    return plan, np.array(track)


def test_walkers_walk_on_the_floor_plan_at_their_speed_and_are_reproduced_from_the_seed():
    params = PeopleParams(count=4)
    plan, track = _walk(params)
    assert np.all(plan.walkable(track[:, :, :2].reshape(-1, 2)))
    walked = np.sum(np.hypot(*np.diff(track[:, :, :2], axis=0).transpose(2, 0, 1)), axis=0)
    assert np.all(walked > 2.0)                       # each of them went somewhere
    speed = np.hypot(track[:, :, 2], track[:, :, 3])
    assert speed.max() <= pm.MAX_SPEED_FACTOR * params.speed_max + 1e-9
    # the robot's start is kept clear at first
    assert np.all(np.hypot(*track[0, :, :2].T) >= params.start_clearance)
    _, again = _walk(params)
    np.testing.assert_array_equal(track, again)
    _, other = _walk(params, seed=1)
    assert not np.allclose(track, other)


def test_people_who_give_way_keep_their_margin_from_the_robot_and_walk_round_it():
    # a route straight through the robot standing between its two waypoints, in the
    # lab's open floor (nothing within 1.7 m of the robot)
    robot = (0.0, 1.5, 0.0)
    route = PersonRoute(waypoints=[Point2d(-1.6, 1.5), Point2d(1.6, 1.5)])
    params = PeopleParams(count=6, routes=[route], speed_min=1.4, speed_max=1.4)
    keep = 0.3 + params.radius + params.robot_margin
    _, track = _walk(params, seconds=30.0, robot=robot)
    gap = np.hypot(track[:, :, 0] - robot[0], track[:, :, 1] - robot[1])
    assert gap.min() >= keep - 0.005        # (the output moved on between updates)
    x = track[:, -1, 0]
    there = int(np.argmax(x > 1.4))
    assert x[there] > 1.4 and (x[there:] < -1.4).any()       # round it, there and back
    # without giving way, the route walks into it
    _, blind = _walk(dc.replace(params, give_way=False), seconds=30.0, robot=robot)
    assert np.hypot(blind[:, -1, 0] - robot[0], blind[:, -1, 1] - robot[1]).min() < keep - 0.2


@given(seed=st.integers(0, 10_000))
@settings(max_examples=60, deadline=None)
def test_keep_clear_never_steps_inside_and_steps_out(seed):
    rng = np.random.default_rng(seed)
    p = rng.uniform(-2, 2, (20, 2))
    v = rng.uniform(-1.5, 1.5, (20, 2))
    speeds = rng.uniform(0.5, 1.4, 20)
    robot, keep, dt = rng.uniform(-0.5, 0.5, 2), 0.85, 0.05
    out = pm.keep_clear_of(p, v, robot, keep, dt, speeds)
    before = np.hypot(*(p - robot).T)
    after = np.hypot(*(p + dt * out - robot).T)
    outside = before >= keep
    assert np.all(after[outside] >= keep - 1e-9)
    # (nor moved on at that velocity for another step, as the people's output moves them)
    assert np.all(np.hypot(*(p + 2 * dt * out - robot).T)[outside] >= keep - 1e-9)
    assert np.all(after[~outside] > before[~outside])
    clear = outside & (np.hypot(*(p + dt * v - robot).T) >= keep) \
        & (np.hypot(*(p + 2 * dt * v - robot).T) >= keep)
    np.testing.assert_array_equal(out[clear], v[clear])


def test_a_person_on_a_route_walks_its_waypoints_in_turn_and_pauses_there():
    params = PeopleParams(routes=[PersonRoute(waypoints=[Point2d(-1.0, 1.5),
                                                         Point2d(1.5, 1.5)])],
                          pause_min=2.0, pause_max=2.0, speed_min=1.0, speed_max=1.0)
    _, track = _walk(params, seconds=20.0, robot=(0.0, -1.0, 0.0))
    x = track[:, 0, 0]
    assert x.max() > 1.4 and x[x.argmax():].min() < -0.9      # there and back again
    still = np.hypot(track[:, 0, 2], track[:, 0, 3]) == 0
    assert still.sum() >= 4                                   # its pauses (0.5 s samples)


def test_a_walker_heads_for_points_of_its_own_region_of_the_floor():
    """Two rooms with no door between them (as a pocket of floor beside a wall, or the strip
    outside a map's walls): a walker's next points are drawn from its own room — each a
    walk it can make — and one off the free cells may head anywhere."""
    free = np.zeros((10, 21), bool)
    free[1:9, 1:10] = free[1:9, 12:20] = True
    i, j = np.nonzero(free)
    plan = FloorPlan(free=free, origin=np.zeros(2), resolution=0.1,
                     cells=np.column_stack([(j + 0.5) * 0.1, (i + 0.5) * 0.1]))
    left = plan.region_cells((0.35, 0.45))
    right = plan.region_cells((1.55, 0.45))
    assert (len(left), len(right)) == (8 * 9, 8 * 8)
    assert np.all(plan.cells[left, 0] < 1.0) and np.all(plan.cells[right, 0] > 1.2)
    assert len(left) + len(right) == len(plan.cells)
    assert len(plan.region_cells((1.05, 0.45))) == len(plan.cells)     # (in the wall)
    walled = FloorPlan(free=np.zeros((4, 4), bool), origin=np.zeros(2), resolution=0.1,
                       cells=np.zeros((0, 2)))
    assert walled.members == {} and len(walled.region_cells((0.15, 0.15))) == 0


def test_bad_people_get_one_line():
    world = load_world(resolve_world_path("lab"))
    params = PeopleParams(routes=[PersonRoute(waypoints=[Point2d(100.0, 100.0)])])
    plan = floor_plan(world, params)
    with pytest.raises(ScenarioError, match=r"people.routes\[0\].waypoints\[0\].*outside"):
        check_people(plan, params, (0.0, 0.0), 0.3)
    params = PeopleParams(routes=[PersonRoute(waypoints=[Point2d(0.1, 0.0)])])
    with pytest.raises(ScenarioError, match=r"routes\[0\] starts on the robot's start"):
        check_people(plan, params, (0.0, 0.0), 0.3)
    walled = FloorPlan(free=np.zeros((4, 4), bool), origin=np.zeros(2), resolution=0.1,
                       cells=np.zeros((0, 2)))
    with pytest.raises(ScenarioError, match="no room for a person to walk"):
        check_people(walled, PeopleParams(count=1), (0.0, 0.0), 0.3)
    for text, match in (("people: {count: -1}", "people.count must be"),
                        ("people: {count: 500}", "people.count must be"),
                        ("people: {speed_min: 2.0}", "speed_min must be at most"),
                        ("people: {routes: [{waypoints: []}]}", "has no waypoints")):
        with pytest.raises(ScenarioError, match=match):
            load_scenario(scenario_text=text)


def test_the_map_forgets_what_walked_away_but_not_a_wall_or_a_table_top():
    def grid(clear):
        return OccupancyGrid.empty((0.0, 0.0), 0.1, 1.0, 1.0, 1, band=(0.8, 1.2),
                                   layer_height=0.1, max_unseen_gap=0.0, clear_moved=clear)

    for clear in (False, True):
        g = grid(clear)
        # a person seen at 0.95 m, many times; a table's top at 1.15 m
        g.add_hits([[0.55, 0.55]] * 10, [0.95] * 10)
        g.add_hits([[0.25, 0.25]] * 3, [1.15] * 3)
        assert g.occupied()[5, 5] and g.occupied()[2, 2]
        # a beam crosses the person's cell at the height it was seen (one frame), and the
        # table's at every layer under its top
        g.add_free([[0.55, 0.55]], [0.95])
        g.add_free([[0.25, 0.25]] * 3, [0.85, 0.95, 1.05])
        assert g.occupied()[5, 5] == (not clear)
        assert g.occupied()[2, 2]
        # a wall's face: a beam grazes its cell in the frame that another meets it there
        g.add_hits([[0.75, 0.75]], [0.95])
        for _ in range(5):
            g.add_hits([[0.75, 0.75]], [0.95])
            g.add_free([[0.75, 0.75]], [0.95], returns=[[0.75, 0.75]])
        assert g.occupied()[7, 7]
        # a crossing at other heights than the returns': nothing forgotten; at one of
        # them: its returns only
        g.add_hits([[0.45, 0.85]] * 3, [0.85, 0.85, 1.05])
        g.add_free([[0.45, 0.85]] * 2, [0.95, 1.15])
        assert g.hits[8, 4] == 3
        g.add_free([[0.45, 0.85]], [1.05])
        assert g.hits[8, 4] == (3 if not clear else 2) and g.occupied()[8, 4]

def test_the_map_forgets_a_person_it_cannot_see_again_at_its_height_after_the_decay():
    g = OccupancyGrid.empty((0.0, 0.0), 0.1, 1.0, 1.0, 1, band=(0.8, 1.2), layer_height=0.1,
                            max_unseen_gap=0.0, clear_moved=True, moved_decay=5.0)
    g.add_hits([[0.55, 0.55], [0.25, 0.25], [0.75, 0.75]], [1.15, 1.15, 1.15], t=0.0)
    g.add_hits([[0.45, 0.15]], t=0.0)                       # (no height: never forgotten)
    # beams pass the first and the third below the height they returned from; the second
    # is never crossed again (out of view); the third returns again at 3 s
    g.add_free([[0.55, 0.55], [0.75, 0.75], [0.45, 0.15]], [0.85, 0.85, 0.85])
    g.add_hits([[0.75, 0.75]], [1.15], t=3.0)
    g.add_free([[0.75, 0.75]], [0.85])
    g.forget_stale(4.9)
    assert g.occupied()[5, 5] and g.occupied()[2, 2] and g.occupied()[7, 7]
    g.forget_stale(5.0)
    assert not g.occupied()[5, 5]
    assert g.occupied()[2, 2] and g.occupied()[7, 7] and g.occupied()[1, 4]
    g.forget_stale(8.0)
    assert not g.occupied()[7, 7] and g.occupied()[2, 2] and g.occupied()[1, 4]


def test_the_run_counts_contacts_in_two_kinds_and_the_closest_approach():
    from mssr_drake.experiments.navigation import people_metrics
    from mssr_drake.world import load_robot_geometry

    s = load_scenario()
    s.people.count = 1
    r = load_robot_geometry().footprint_radius + s.people.radius
    t = np.arange(0.0, 10.0, 0.1)
    truth = np.zeros((len(t), 3))
    truth[:50, 0] = 0.2 * t[:50]                # the robot drives 1 m, then stands
    truth[50:, 0] = truth[49, 0]
    person = np.zeros((len(t), 4))
    person[:, 0] = 5.0
    person[20:25, 0] = truth[20:25, 0] + r - 0.05   # it drives into a person (moving)
    person[70:75, 0] = truth[70:75, 0] + r - 0.02   # a person walks into it at rest
    person[30:33, 0] = truth[30:33, 0] - r + 0.03   # and one into its back as it drives on
    # and one into its flank, a little ahead of abeam (80° off the way it drives: its speed
    # toward them 0.035 m/s, a sixth of its speed), as it drives on
    flank = np.radians(80.0)
    person[40:43, 0] = truth[40:43, 0] + (r - 0.02) * math.cos(flank)
    person[40:43, 1] = (r - 0.02) * math.sin(flank)
    gap = pm.clearances(truth[:, :2], load_robot_geometry().footprint_radius,
                        person[:, None, :2], s.people.radius)
    m = people_metrics(t, truth, person[:, None, :2], gap, s)
    assert m["collisions_with_people"] == 1 and m["contacts_by_people"] == 3
    assert m["contacts_while_moving"] == 2
    assert m["closest_approach_m"] == pytest.approx(-0.05)
    assert m["count"] == 1


def test_the_laser_and_the_sonar_see_a_person_standing_ahead():
    from mssr_drake.systems.station.builder import MakeSimulatedStation
    from mssr_drake.world import load_robot_geometry

    s = load_scenario()
    s.world = "lab"
    s.initial_pose.x = s.initial_pose.y = s.initial_pose.theta_deg = 0.0
    s.scanner.mode = "fixed"
    s.scanner.range_noise_std = 0.0
    s.scanner.range_bias_bound = 0.0
    s.sensors.sonar.noise_std = 0.0
    s.people.routes = [PersonRoute(waypoints=[Point2d(1.5, 0.0)])]     # it stands there
    s.people.pause_min = s.people.pause_max = 100.0
    station = MakeSimulatedStation(s)
    sim = Simulator(station)
    station.GetInputPort("base.wheel_speed_command").FixValue(
        station.GetMyMutableContextFromRoot(sim.get_mutable_context()), np.zeros(2))
    sim.AdvanceTo(0.5)
    ctx = station.GetMyContextFromRoot(sim.get_context())
    scan = station.GetOutputPort("scanner.scan").Eval(ctx)
    ahead = int(np.argmin(np.abs(scan.angles - math.pi / 2)))
    geometry = load_robot_geometry()
    laser_x = geometry.laser_rays_W(np.zeros((1, 1, 3)), np.zeros((1, 1)),
                                    np.array([[math.pi / 2]]))[0][0][0, 0]
    assert scan.ranges[ahead] == pytest.approx(1.5 - 0.25 - laser_x, abs=0.002)
    sonar = np.asarray(station.GetOutputPort("sonar.ranges").Eval(ctx))
    front = list(geometry.sonars).index("sonar_front")
    assert sonar[front] == pytest.approx(1.5 - 0.25 - 0.25, abs=0.011)
    people = np.asarray(station.GetOutputPort("people.state").Eval(ctx)).reshape(-1, 4)
    np.testing.assert_allclose(people[0], [1.5, 0.0, 0.0, 0.0])


def test_the_studies_carry_the_people_figures_of_a_run():
    from mssr_drake.experiments.studies import people_figures

    assert people_figures({"collisions": 0}) == {}
    m = {"people": {"count": 8, "closest_approach_m": 0.4, "contacts_by_people": 1, "waits": 2,
                    "waited_s": 7.5, "contacts_while_moving": 1}}
    m["people"]["closest_moving_m"] = 0.5
    assert people_figures(m) == {"people": 8, "closest_person_m": 0.4, "contacts_by_people": 1,
                                 "closest_moving_person_m": 0.5, "waits": 2, "waited_s": 7.5,
                                 "contacts_while_moving": 1}


def test_a_person_in_front_of_a_landmark_hides_it_from_the_camera():
    from mssr_drake.systems.station.sensors_math import landmarks_in_view
    from mssr_drake.world import load_robot_geometry

    world = load_world(resolve_world_path("lab"))
    s = load_scenario()
    landmark = world.landmarks[0]["p_W"]                  # (-1.9, 3.5, 1.6)
    pose = np.array([-1.9, 0.5, math.pi / 2])             # below it, facing it
    offset = load_robot_geometry().camera_offset
    seen = [j for j, _ in landmarks_in_view(world, pose, offset, s.sensors.camera)]
    assert 0 in seen
    between = np.array([[landmark[0], 2.0]])              # a person half way, 1.7 m tall
    hidden = [j for j, _ in landmarks_in_view(world, pose, offset, s.sensors.camera,
                                              (between, 0.25, 1.7))]
    assert 0 not in hidden
    aside = np.array([[landmark[0] + 1.5, 2.0]])
    assert 0 in [j for j, _ in landmarks_in_view(world, pose, offset, s.sensors.camera,
                                                 (aside, 0.25, 1.7))]


def test_a_beam_that_passes_a_persons_cell_out_of_the_band_lets_it_be_forgotten():
    """A person seen at band height, then passed only below the band (a scan pitched down,
    from nearer): the band is never crossed there, but the beams passed by — after the
    decay it is forgotten; a cell the same frame returned from is not passed."""
    from mssr_drake.systems.navigation.projection_math import (
        height_segments,
        horizontal_samples,
    )

    g = OccupancyGrid.empty((0.0, 0.0), 0.1, 1.0, 1.0, 1, band=(0.8, 1.2), layer_height=0.1,
                            max_unseen_gap=0.0, clear_moved=True, moved_decay=5.0)
    g.add_hits([[0.55, 0.55], [0.25, 0.55]], [1.15, 1.15], t=0.0)
    # a ray from (0.05, 0.55, 0.5) along +x, falling 0.1 per metre: below the band all along
    origins = np.array([[0.05, 0.55, 0.5]])
    directions = np.array([[1.0, 0.0, -0.1]]) / math.hypot(1.0, 0.1)
    band_in, band_out = height_segments(origins, directions, np.array([0.9]), 0.8, 1.2)
    assert not band_out > band_in                          # (the band: never crossed)
    t_in, t_out = height_segments(origins, directions, np.array([0.9]), 0.0, 2.0)
    g.mark_passed(horizontal_samples(origins, directions, t_in, t_out, g.resolution),
                  returns=[[0.25, 0.55]])
    g.forget_stale(5.0)
    assert not g.occupied()[5, 5]                          # passed by: forgotten
    assert g.occupied()[5, 2]                              # returned from: kept


def test_a_clearing_forgets_the_sensors_returns_round_the_robot_but_not_the_known_map():
    g = OccupancyGrid.empty((0.0, 0.0), 0.1, 10.0, 10.0, 1, band=(0.8, 1.2), layer_height=0.1,
                            max_unseen_gap=0.0, clear_moved=True, moved_decay=5.0)
    g.add_hits([[1.05, 1.05]])                              # the known map's (no height)
    g.add_hits([[1.55, 1.05], [1.55, 1.05], [8.05, 8.05]], [1.15, 1.15, 1.15], t=0.0)
    g.add_hits([[1.05, 1.05]], [0.95], t=0.0)               # and a sensed return on it
    g.forget_around((1.0, 1.0), 3.0)
    assert g.hits[10, 15] == 0 and g.hits[10, 10] == 1     # the sensors' gone, the map kept
    assert g.occupied()[80, 80]                             # beyond the radius: kept
    frozen = g.frozen()
    with pytest.raises(ValueError, match="frozen"):
        frozen.forget_around((8.0, 8.0), 1.0)


def test_the_walkers_random_stream_copies_as_a_generator_would_draw():
    """The walkers' state keeps its Generator as the PCG64 state (a copy costs integers,
    not a Generator): a copy draws what the original draws next, independently of it."""
    import copy

    from mssr_drake.systems.station.people import RandomStream

    reference = np.random.default_rng(11)
    stream = RandomStream(np.random.default_rng(11))
    assert [stream.integers(50) for _ in range(5)] == [reference.integers(50) for _ in range(5)]
    twin = copy.deepcopy(stream)
    drawn = [stream.uniform(0.0, 2.0) for _ in range(4)]
    assert [twin.uniform(0.0, 2.0) for _ in range(4)] == drawn       # the same stream
    assert drawn == [reference.uniform(0.0, 2.0) for _ in range(4)]
    assert copy.deepcopy(twin).integers(1000) == stream.integers(1000)
