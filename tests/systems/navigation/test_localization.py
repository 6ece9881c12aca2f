"""Localization on a known map, as a user runs it: ``mssr navigate --map`` told where it starts
or not, a kidnap, a map that does not fit, a stale building, the mistakes — in a small
building made from a SLAM-like map (8 m × 12 m: a corridor, four rooms)."""

import json
import math

import numpy as np
import pytest

from mssr_drake.cli import main
from mssr_drake.map_world import sample_floor_plan, stale_walls, world_from_map
from mssr_drake.maps import FREE, OCCUPIED, read_ros_map, save_image_map
from mssr_drake.messages import LOST, TRACKING, LocalizationStatus

START, GOAL = (-2.2, -3.0, 0.0), (2.5, 3.0, 90.0)
WHEELS = "{sensors: {encoders: {right_wheel_radius_error: 0.02, left_wheel_radius_error: -0.01}}}"


@pytest.fixture(scope="module")
def building(tmp_path_factory):
    """(world.sdf, map.yaml) of the small building (its doors wide enough for the robot)."""
    folder = tmp_path_factory.mktemp("building")
    image = sample_floor_plan(8, 12, 0.05, rng=np.random.default_rng(6), speckle=5)
    _, yaml_path = save_image_map(image, folder / "plan", 0.05, (-4.5, -6.5, 0.0))
    world_from_map(yaml_path, folder / "world")
    return folder / "world" / "world.sdf", yaml_path


def _navigate(out, building, *extra):
    world, known_map = building
    code = main(["navigate", "--world", str(world), "--map", str(known_map),
                 f"--start={START[0]},{START[1]},{START[2]}",
                 f"--goal={GOAL[0]},{GOAL[1]},{GOAL[2]}", "--set", WHEELS, "--out", str(out),
                 "--quiet", *extra])
    return code, json.loads((out / "summary.json").read_text()) if code in (0, 1) else None


@pytest.fixture(scope="module")
def tracked(building, tmp_path_factory):
    out = tmp_path_factory.mktemp("tracked") / "run"
    return out, *_navigate(out, building)


def test_told_where_it_starts_the_robot_tracks_to_millimetres_and_stops_at_the_goal(tracked):
    out, code, summary = tracked
    assert code == 0 and summary["reached_goal"] and summary["collisions"] == 0
    loc = summary["localization"]
    assert loc["mode"] == "tracking" and loc["final_state"] == "tracking" and loc["losses"] == 0
    assert loc["position_error_rms_m"] < 0.01 and loc["position_error_max_m"] < 0.03
    assert loc["heading_error_rms_deg"] < 0.5
    assert loc["map_matches"]["accepted"] > 50
    assert summary["final_position_error_m"] <= summary["goal_tolerance_m"]
    header = (out / "log.csv").read_text().splitlines()[0].split(",")
    assert "localization_state" in header and "match_score" in header


def test_with_the_map_the_first_plan_is_the_real_route(tracked, building):
    # the planner's static layer: without the map, the first plan crosses the unknown beyond
    # the room's walls; with it, the route out by the doors, which the robot then drove
    from mssr_drake.experiments.navigation import navigation_scenario
    from mssr_drake.systems.navigation.builder import initial_grid
    from mssr_drake.systems.navigation.planner_math import plan_on_grid

    _, _, with_map = tracked
    world, known_map = building
    goal = np.array([GOAL[0], GOAL[1], math.radians(GOAL[2])])
    lengths = {}
    for name, m in (("blind", None), ("map", known_map)):
        s = navigation_scenario(world=world, map=m, start=START, goal=GOAL,
                                scenario_name="navigate")
        plan = plan_on_grid(initial_grid(s), np.zeros((0, 2)), START[:2], goal,
                            robot_radius=0.37, margin=0.3, lethal_radius=0.27)
        lengths[name] = plan.length
    straight = math.hypot(GOAL[0] - START[0], GOAL[1] - START[1])
    assert lengths["blind"] < straight + 0.5 and lengths["map"] > straight + 2.0
    assert abs(with_map["planned_length_m"] - lengths["map"]) < 0.5
    assert abs(with_map["planned_length_m"] - with_map["path_length_m"]) < 2.0


def test_a_diagram_built_by_hand_maps_the_building_it_is_given(building):
    """``MakeClosedLoop`` of a scenario that names the building's map (no command to fit the
    map): the navigation map covers the known map (``map.extent: auto``), or with ``extent:
    world`` the world's bounds and 1 m round them; with neither, the paper's 20 m round the
    start; ``known_map`` without a map is one line."""
    import mssr_drake as mssr
    from mssr_drake.maps import read_known_map
    from mssr_drake.scenario import ScenarioError
    from mssr_drake.world import load_world

    world, known_map = building

    static = {}

    def grid_of(*text):
        s = mssr.load_scenario(scenario_name="navigate", scenario_text=[
            f"world: '{world}'", "initial_pose: {x: -2.2, y: -3.0, theta_deg: 0.0}", *text])
        loop = mssr.MakeClosedLoop(s)
        context = loop.diagram.CreateDefaultContext()
        grid = loop.navigation.GetOutputPort("navigation_map").Eval(
            loop.navigation.GetMyContextFromRoot(context))
        static[text] = loop.navigation.GetSubsystemByName("planner").static_grid
        return grid.origin, np.array(grid.shape[::-1]) * grid.resolution   # (x0, y0), (w, h)

    corners = read_known_map(known_map).world_corners()
    origin, size = grid_of(f"localization: {{map: '{known_map}'}}")
    # (the planner's search bounded by the cost to the goal on the map's static layer: the
    # navigation map it starts from)
    planner_static = static[(f"localization: {{map: '{known_map}'}}",)]
    assert planner_static.occupied().sum() > 0
    np.testing.assert_allclose(planner_static.origin, origin, atol=1e-12)
    np.testing.assert_allclose(origin, corners.min(axis=0), atol=1e-9)
    np.testing.assert_allclose(size, corners.max(axis=0) - corners.min(axis=0), atol=0.05)
    lo, hi = load_world(world).xy_bounds(1.0)
    origin, size = grid_of("map: {extent: world}")
    np.testing.assert_allclose(origin, lo, atol=1e-9)
    np.testing.assert_allclose(size, np.asarray(hi) - lo, atol=0.05)
    origin, size = grid_of()
    assert static[()] is None
    np.testing.assert_allclose(origin, (-2.2 - 10.0, -3.0 - 10.0), atol=1e-9)
    np.testing.assert_allclose(size, (20.0, 20.0), atol=1e-9)
    with pytest.raises(ScenarioError, match="map.extent known_map needs localization.map"):
        mssr.load_scenario(scenario_text=["map: {extent: known_map}"])


def test_not_told_where_it_starts_the_robot_finds_itself_without_driving(building, tmp_path):
    code, summary = _navigate(tmp_path / "global", building, "--localize", "global")
    assert code == 0 and summary["reached_goal"]
    loc = summary["localization"]
    assert loc["mode"] == "global" and loc["relocalizations"] >= 1
    assert loc["time_to_localize_s"] < 3.0 + 10.0        # the first frame at 3 s
    assert loc["time_in_state_s"]["global"] + loc["time_in_state_s"]["ambiguous"] < 10.0
    assert loc["position_error_max_m"] < 0.05             # judged from the localization on


def test_a_kidnapped_robot_notices_and_finds_itself_again(building):
    from mssr_drake.experiments.navigation import navigation_scenario, run_navigation

    world, known_map = building
    s = navigation_scenario(world=world, map=known_map, start=START, goal=GOAL,
                            scenario_name="navigate", overrides=[WHEELS])
    t_kidnap, carried_to = 16.0, (2.6, -3.2, 1.0)         # into the room across the corridor
    run = run_navigation(s, kidnap=(t_kidnap, carried_to))
    t = run["t"]
    state = np.asarray(LocalizationStatus(*run["series"]["localization_status"].T).state, int)
    assert np.all(state[(t > 4.0) & (t < t_kidnap)] == TRACKING)
    noticed = t[(t >= t_kidnap) & (state == LOST)]
    assert len(noticed) and noticed[0] - t_kidnap <= 2.0
    found = t[(t > noticed[0]) & (state == TRACKING)]
    assert len(found) and found[0] - t_kidnap <= 15.0
    est, truth = run["series"]["pose_estimate"], run["truth"]
    later = t > found[0] + 1.0
    assert np.hypot(*(est[later, :2] - truth[later, :2]).T).max() < 0.05
    assert run["metrics"]["reached_goal"] and run["metrics"]["collisions"] == 0


def test_a_map_whose_frame_is_not_the_worlds_is_refused_before_driving(building, tmp_path,
                                                                        capsys):
    world, known_map = building
    shifted = tmp_path / "shifted.yaml"
    text = known_map.read_text().replace("origin: [-4.5, -6.5, 0.0]", "origin: [-4.5, -8.0, 0.0]")
    assert "-8.0" in text
    shifted.write_text(text.replace("image: plan.pgm", f"image: {known_map.parent / 'plan.pgm'}"))
    out = tmp_path / "run"
    code = main(["navigate", "--world", str(world), "--map", str(shifted),
                 f"--start={START[0]},{START[1]},0", "--goal=2.5,3,90", "--out", str(out),
                 "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "do not fit the map" in err[0]
    assert not out.exists()


@pytest.mark.parametrize("args, says", [
    (["--localize", "global"], "needs the building's map"),
    (["--map", "MISSING.yaml"], "cannot read"),
    (["--map", "NOT_A_MAP.yaml"], "not a map_server YAML"),
])
def test_bad_localization_input_gets_one_line(building, tmp_path, capsys, args, says):
    world, known_map = building
    (tmp_path / "NOT_A_MAP.yaml").write_text("just: a mapping\n")
    args = [str(tmp_path / a) if a.endswith(".yaml") else str(known_map) if a == "PLAN" else a
            for a in args]
    out = tmp_path / "run"
    code = main(["navigate", "--world", str(world), "--out", str(out), "--quiet", *args])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and says in err[0], err
    assert not out.exists()


def test_a_map_that_does_not_cover_the_goal_is_refused(building, tmp_path, capsys):
    world, known_map = building
    # the world made of only the map's lower half: the goal lies beyond the map's half
    ros_map = read_ros_map(known_map)
    half = np.full(ros_map.cells.shape[0] // 2, 0)
    image = np.where(ros_map.cells[:len(half)] == OCCUPIED, 0,
                     np.where(ros_map.cells[:len(half)] == FREE, 254, 205))[::-1]
    _, small = save_image_map(image, tmp_path / "lower", 0.05, (-4.5, -6.5, 0.0))
    code = main(["navigate", "--world", str(world), "--map", str(small),
                 f"--start={START[0]},{START[1]},0", f"--goal={GOAL[0]},{GOAL[1]},0",
                 "--out", str(tmp_path / "run"), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "does not cover the goal" in err[0]


def test_the_localization_study_counts_what_the_truth_says(building, tmp_path):
    world, known_map = building
    out = tmp_path / "study"
    code = main(["montecarlo", "localization", "--world", str(world), "--map", str(known_map),
                 "--global", "--runs", "1", "--workers", "1", "--out", str(out), "--quiet"])
    summary = json.loads((out / "summary.json").read_text())
    assert code in (0, 1) and summary["succeeded"] == 1
    pooled = summary["localization"]
    assert pooled["samples"] == 1 and pooled["confident_wrong"] == 0
    assert pooled["localized_in_time"] == 1.0 and pooled["position_rms_m"] < 0.02
    assert (out / "errors.png").is_file()
    rows = (out / "samples.csv").read_text().splitlines()
    assert "right_wheel_radius_error" in rows[0] and "time_to_localize_s" in rows[0]
    assert main(["montecarlo", "localization", "--world", str(world), "--runs", "1",
                 "--out", str(tmp_path / "no_map")]) == 2
    assert main(["montecarlo", "ekf", "--kidnap", "--out", str(tmp_path / "ekf")]) == 2
    assert main(["montecarlo", "navigation", "--map", str(known_map), "--runs", "1",
                 "--out", str(tmp_path / "no_world")]) == 2


def test_the_navigation_study_on_the_map_draws_odometry_errors_and_judges_by_the_truth(
        building, tmp_path):
    world, known_map = building
    out = tmp_path / "study"
    code = main(["montecarlo", "navigation", "--world", str(world), "--map", str(known_map),
                 "--runs", "1", "--workers", "1", "--out", str(out), "--quiet"])
    summary = json.loads((out / "summary.json").read_text())
    assert code in (0, 1) and summary["succeeded"] == 1
    assert str(known_map) in (out / "scenario.yaml").read_text()     # localized on it
    rows = (out / "samples.csv").read_text().splitlines()
    header, row = rows[0].split(","), rows[1].split(",")
    errors = [float(row[header.index(k)]) for k in ("right_wheel_radius_error",
                                                     "left_wheel_radius_error",
                                                     "wheel_base_error")]
    assert all(0 < abs(e) <= 0.02 for e in errors)


def test_a_stale_building_changes_a_share_of_the_maps_boxes_and_no_more(building):
    _, known_map = building
    ros_map = read_ros_map(known_map)
    walls, free = ros_map.cells == OCCUPIED, ros_map.cells == FREE
    same, counts = stale_walls(walls, free, 0.05, 0.0, np.random.default_rng(0))
    assert np.array_equal(same, walls) and sum(counts.values()) == 0
    a, ca = stale_walls(walls, free, 0.05, 0.5, np.random.default_rng(1))
    b, cb = stale_walls(walls, free, 0.05, 0.5, np.random.default_rng(1))
    assert np.array_equal(a, b) and ca == cb                      # seeded
    assert ca["removed"] + ca["moved"] + ca["gone"] >= 5 and not np.array_equal(a, walls)
    assert np.all(a[~walls] <= free[~walls])         # nothing new outside the free space


def test_the_ekf_knows_the_odometry_noise_since_a_delayed_measurement():
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from mssr_drake.scenario import EkfParams, RobotParams
    from mssr_drake.systems.navigation.ekf import Ekf

    params, robot = EkfParams(), RobotParams()
    builder = DiagramBuilder()
    ekf = builder.AddSystem(Ekf(params=params, robot=robot, period=0.02, x0=[0, 0, 0]))
    wheels = builder.AddSystem(ConstantVectorSource([5.0, 3.0]))
    builder.Connect(wheels.get_output_port(), ekf.GetInputPort("wheel_speed_measured"))
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(0.3)
    s = ekf.GetOutputPort("state").Eval(ekf.GetMyContextFromRoot(simulator.get_context()))
    q = params.delta * (5.0 ** 2 + 3.0 ** 2) + 2 * params.q_floor
    step = robot.wheel_radius * 0.02
    periods = round((s.time_valid - 0.1) / 0.02)
    C, noise = s.lag_at(0.1)               # the process noise since t = 0.1 and cov(e, it)
    # the heading's: eq. 7's Q through eq. 2 (Δθ = R dt (ω_R − ω_L)/L), summed over the periods
    np.testing.assert_allclose(noise[2, 2], periods * (step / robot.wheel_base) ** 2 * q,
                               rtol=1e-3)
    assert noise[0, 0] > 0 and noise[1, 1] > 0
    np.testing.assert_allclose(C[:3, :3], noise[:3, :3], rtol=1e-9)  # no correction since
    assert not s.lag_at(s.time_valid).any()


def _room_image(width=6.0, height=4.0, res=0.05, marked=False):
    """A room's map image (rows top-down): walls 0.2 m thick, a pillar at its centre (the room
    the same turned by a half turn), and with ``marked`` a box in one corner (not so)."""
    margin = 0.5
    nx, ny = int(round((width + 2 * margin) / res)), int(round((height + 2 * margin) / res))
    image = np.full((ny, nx), 205, np.uint8)

    def fill(x0, y0, x1, y1, value):             # metres from the room's lower-left corner
        image[ny - int(round((y1 + margin) / res)):ny - int(round((y0 + margin) / res)),
              int(round((x0 + margin) / res)):int(round((x1 + margin) / res))] = value

    fill(0, 0, width, height, 0)
    fill(0.2, 0.2, width - 0.2, height - 0.2, 254)
    fill(width / 2 - 0.3, height / 2 - 0.3, width / 2 + 0.3, height / 2 + 0.3, 0)
    if marked:
        fill(0.2, height - 1.0, 0.8, height - 0.2, 0)
    return image


@pytest.mark.parametrize("marked", [False, True])
def test_in_a_room_the_same_turned_the_robot_is_ambiguous_never_wrong(tmp_path, marked):
    from mssr_drake.experiments.navigation import navigation_scenario, run_navigation

    _, known_map = save_image_map(_room_image(marked=marked), tmp_path / "room", 0.05,
                                  (-3.5, -2.5, 0.0))
    world_from_map(known_map, tmp_path / "world")
    s = navigation_scenario(world=tmp_path / "world" / "world.sdf", map=known_map,
                            localize="global", start=(-1.5, -0.9, 20.0), goal=(1.5, 0.9, 0.0),
                            scenario_name="navigate")
    s.navigation.time_limit = "fixed"
    s.simulation_duration = 25.0
    run = run_navigation(s)
    status = LocalizationStatus(*run["series"]["localization_status"].T)
    state, t = np.asarray(status.state, int), run["t"]
    est, truth = run["series"]["pose_estimate"], run["truth"]
    wrong = np.hypot(*(est[:, :2] - truth[:, :2]).T) > 0.5
    # (the EKF takes a relocalization at its next update, up to 20 ms after the localizer's)
    set_at = t[np.flatnonzero(np.diff(status.relocalizations) > 0) + 1]
    settling = np.any((t[:, None] >= set_at) & (t[:, None] < set_at + 0.05), axis=1)
    assert not np.any((state == TRACKING) & wrong & ~settling)   # never a confident wrong pose
    assert run["metrics"]["collisions"] == 0
    if marked:
        assert run["metrics"]["localization"]["time_to_localize_s"] < 12.0
    else:
        assert np.any(state == 2) and not np.any(state == TRACKING)   # ambiguous, to the end
        # turned all round without a pose, it moved to see more (and turned again there)
        assert np.hypot(*(truth[:, :2] - truth[0, :2]).T).max() > 0.5
