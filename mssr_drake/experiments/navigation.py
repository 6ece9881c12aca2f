"""Map-based navigation (§4, §6 fig. 13–14): scan, map, plan, drive with the EKF in the loop.

:func:`run_navigation` runs one scenario with ``navigation.enabled`` and
returns its logs and metrics; :func:`write_navigation_run` writes one run's
``log.csv``, ``trajectory.png`` and ``replay.html``. ``mssr navigate`` is one
run in any world; ``mssr experiment fig13`` is the paper's three:

- ``arch``: ``arch_corridor.sdf`` from (0, 0, 0) to (0, 7, 0) on the 2D map
  from the 3D scan taken at the start (the gate's crossbar is in the band);
- ``arch+obstacle``: the same with a low crate on the route, below the band
  and so not in the map, that the potential field avoids;
- ``arch_2d_only``: the same map made from a single 2D scan at 0.40 m instead of
  the band: the gate looks open, and the robot heads through it.

Collisions are checked against the true geometry with the robot's collision
geometry from its SDF (:class:`~mssr_drake.world.ClearanceChecker`).
"""

import copy
import math
from pathlib import Path

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from mssr_drake.diagram import AddClosedLoop, ClosedLoop, advance, make_simulator
from mssr_drake.diagram_svg import diagram_svg
from mssr_drake.experiments.map_localization import MatchLogger, localization_metrics
from mssr_drake.lms import frame_period
from mssr_drake.maps import FREE, OCCUPIED, cells_at, read_known_map
from mssr_drake.messages import (
    FAILED,
    LOST,
    REACHED,
    STATUS_NAMES,
    WAITING,
    FieldStatus,
    LocalizationStatus,
    PlannerStatus,
    SafetyStatus,
)
from mssr_drake.numeric import path_length, wrap_angle
from mssr_drake.plotting import draw_map, draw_pose, draw_unmapped_obstacles, plt
from mssr_drake.results import save_figure, write_csv, write_json, write_text_atomic
from mssr_drake.scenario import (
    DEFAULT_NAVIGATION_SCENARIO,
    Scenario,
    ScenarioError,
    load_scenario,
    validate_scenario,
)
from mssr_drake.systems.navigation.builder import initial_grid
from mssr_drake.systems.navigation.planner_math import PlanningError
from mssr_drake.systems.station.builder import station_plant
from mssr_drake.world import (
    ClearanceChecker,
    load_robot_geometry,
    load_world,
    resolve_world_path,
    robot_collisions,
)

#: fig. 13's runs and their scenario names in models/mssr.scenarios.yaml.
FIG13_RUNS = {"arch": "fig13_arch", "arch+obstacle": "fig13_arch_obstacle",
              "arch_2d_only": "fig13_arch_2d_only"}

#: What each run of fig. 13 navigates on (its trajectory.png's title).
FIG13_MAPS = {"arch": "the 2D map of the 3D scan",
              "arch+obstacle": "the 2D map of the 3D scan, an obstacle on the way",
              "arch_2d_only": "the map of a level 2D scan (the arch's crossbar unseen)"}

NAVIGATION_LOGS = ("pose_estimate", "planner_status", "field_status", "safety_status",
                   "localization_status", "ekf.covariance", "people.state")


def check_navigation_scenario(scenario: Scenario) -> ClearanceChecker:
    """Refuses, with one line, a start or goal outside the world or the map or where the
    robot would stand inside an obstacle, or a start with no room to turn in place.
    Returns the world's clearance checker (for the run's collision check)."""
    if scenario.world is None:
        raise ScenarioError("navigation needs a world (scenario.world or --world)")
    world_path = resolve_world_path(scenario.world)
    world = load_world(world_path)
    grid = initial_grid(scenario)
    lo, hi = world.xy_bounds()
    ny, nx = grid.shape
    g_lo, g_hi = grid.origin, grid.origin + grid.resolution * np.array([nx, ny])
    for what, pose in (("start", scenario.initial_pose), ("goal", scenario.goal_pose)):
        p = np.array(pose.to_vector())
        where = f"{what} ({pose.x:g}, {pose.y:g}, {pose.theta_deg:g}°)"
        if not np.all(np.isfinite(p)):
            raise ScenarioError(f"{where}: not finite")
        if not (lo[0] <= p[0] <= hi[0] and lo[1] <= p[1] <= hi[1]):
            raise ScenarioError(f"{where}: outside the world (x in [{lo[0]:g}, {hi[0]:g}], "
                                f"y in [{lo[1]:g}, {hi[1]:g}])")
        if not (g_lo[0] <= p[0] < g_hi[0] and g_lo[1] <= p[1] < g_hi[1]):
            raise ScenarioError(f"{where}: outside the map (x in [{g_lo[0]:g}, {g_hi[0]:g}), "
                                f"y in [{g_lo[1]:g}, {g_hi[1]:g}); see the map keys)")
        hits = robot_collisions(world_path, p)
        if hits:
            name, part, depth = hits[0]
            raise ScenarioError(f"{where}: the robot would stand inside '{name}': its "
                                f"{part.split('::')[-1]} overlaps it by {100 * depth:.0f} cm")
    check_known_map(scenario)
    # The robot turns in place at the start (to face the goal for its scan): it needs room.
    checker = ClearanceChecker(world_path)
    p = np.array(scenario.initial_pose.to_vector())
    for heading in np.radians(np.arange(0.0, 360.0, 15.0)):
        clearance, name = checker.clearance([p[0], p[1], heading])
        if clearance < 0:
            raise ScenarioError(
                f"start ({p[0]:g}, {p[1]:g}): no room to turn in place there: at "
                f"{np.degrees(heading):.0f}° the robot would overlap '{name}' by "
                f"{-100 * clearance:.0f} cm")
    return checker


def check_known_map(scenario: Scenario) -> None:
    """Refuses, with one line, a known map (``localization.map``) that cannot be used: not a
    map_server map, turned, with no wall or no free cell, not covering the start or the goal,
    or a wall where the robot starts or should stop; and global localization without one."""
    # (what the command set after loading — the world, the poses, the map, the mode — checked
    # as a loaded scenario is)
    validate_scenario(scenario)
    loc = scenario.localization
    if loc.map is None:
        if loc.mode == "global":
            raise ScenarioError("--localize global needs the building's map (--map MAP.yaml): "
                                "the robot finds itself on it")
        return
    if not scenario.ekf.enabled:
        raise ScenarioError("--map: localization on the map needs the EKF (ekf.enabled), "
                            "which fuses its matches")
    ros_map = read_known_map(loc.map)              # (a MapError names what is wrong)
    if ros_map.origin[2] != 0.0:
        raise ScenarioError(f"--map {loc.map}: its origin is turned by {ros_map.origin[2]:g} "
                            "rad; the localizer takes a map whose rows run along the world's x")
    if not (ros_map.cells == OCCUPIED).any():
        raise ScenarioError(f"--map {loc.map}: no occupied cell: nothing to localize on")
    if not (ros_map.cells == FREE).any():
        raise ScenarioError(f"--map {loc.map}: no free cell: nowhere the robot may stand")
    lo, hi = ros_map.world_corners().min(axis=0), ros_map.world_corners().max(axis=0)
    for what, pose in (("start", scenario.initial_pose), ("goal", scenario.goal_pose)):
        if what == "start" and loc.mode == "global":
            continue                                 # (the robot is not told it)
        where = f"{what} ({pose.x:g}, {pose.y:g})"
        if not (lo[0] <= pose.x < hi[0] and lo[1] <= pose.y < hi[1]):
            raise ScenarioError(f"--map {loc.map} does not cover the {where}: it spans x in "
                                f"[{lo[0]:g}, {hi[0]:g}), y in [{lo[1]:g}, {hi[1]:g})")
        if cells_at(ros_map, [pose.x, pose.y]) == OCCUPIED:
            raise ScenarioError(f"--map {loc.map} has a wall at the {where}: is its origin the "
                                "world's?")


def collision_events(clearance: np.ndarray) -> int:
    """How many times the robot came into contact (runs of negative clearance)."""
    touching = np.asarray(clearance) < 0
    return int(np.count_nonzero(touching[1:] & ~touching[:-1]) + (1 if touching[:1].any() else 0))


def run_navigation(scenario: Scenario, *, label: str = "navigate", kidnap=None,
                   log_matches: bool = False, bag: bool = False) -> dict:
    """Simulates one navigation run; returns its logs, final plan, map and metrics
    (``label`` names it on the progress bar). ``kidnap`` = (t, pose): at time t the robot is
    carried to ``pose`` (x, y, θ) without being told (its wheels do not turn). With
    ``log_matches``, the run keeps every map match the localizer made (``matches``). (``pose``
    may be a function of the true pose then.) With ``bag``, it keeps what a rosbag2 bag of
    it needs (``bag``: :func:`~mssr_drake.experiments.bag.add_bag_loggers`' records)."""
    checker = check_navigation_scenario(scenario)
    s = copy.deepcopy(scenario)
    s.navigation.enabled = True
    builder = DiagramBuilder()
    from mssr_drake.experiments.bag import BAG_LOGS, add_bag_loggers

    station, navigation, loggers = AddClosedLoop(
        builder, s, extra_logs=NAVIGATION_LOGS + (BAG_LOGS if bag else ()))
    bag_loggers = add_bag_loggers(builder, station, navigation, s) if bag else None
    matches = None
    if log_matches and navigation.HasOutputPort("map_match"):
        matches = builder.AddNamedSystem("match_logger", MatchLogger(
            period=frame_period(s.scanner)))
        builder.Connect(navigation.GetOutputPort("map_match"), matches.get_input_port())
    diagram = builder.Build()
    loop = ClosedLoop(diagram=diagram, station=station, navigation=navigation, loggers=loggers)
    drawing = diagram_svg(diagram, title=f"mssr {label}")
    simulator = make_simulator(s, loop)
    clock = loop.route_clock
    limit = None if clock is None else (lambda: clock.deadline)
    kidnapped_at = None
    try:
        if kidnap is not None and kidnap[0] < s.simulation_duration:
            advance(simulator, kidnap[0], label=label, limit=limit)
            if simulator.get_context().get_time() >= kidnap[0] - 1e-9:   # (not ended before)
                plant = station_plant(loop.station)
                plant_context = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
                where = kidnap[1]
                if callable(where):        # (of the pose then)
                    where = where(plant.get_pose_output_port().Eval(plant_context))
                plant.set_pose(plant_context, np.asarray(where, float))
                kidnapped_at = float(kidnap[0])
        advance(simulator, s.simulation_duration, label=label, limit=limit)
    except PlanningError as e:
        raise ScenarioError(str(e)) from None
    context = simulator.get_context()
    for logger in loop.loggers.values():   # the final state too (a stop between two logs)
        logger.ForcedPublish(logger.GetMyContextFromRoot(context))
    logs = {name: loop.loggers[name].FindLog(context) for name in loop.loggers}
    t = logs["ground_truth.pose"].sample_times().copy()
    truth = logs["ground_truth.pose"].data().T.copy()
    series = {name: log.data().T.copy() for name, log in logs.items()}
    nav_context = loop.navigation.GetMyContextFromRoot(context)
    _refuse_a_map_that_does_not_fit(s, loop, nav_context)
    plan = loop.navigation.GetOutputPort("plan").Eval(nav_context)
    grid = loop.navigation.GetOutputPort("navigation_map").Eval(nav_context)
    ekf_state = (loop.navigation.GetOutputPort("ekf.state").Eval(nav_context)
                 if loop.navigation.HasOutputPort("ekf.state") else None)
    clearance, nearest = checker.along(truth)
    codes = PlannerStatus(*series["planner_status"].T).code
    code = int(codes[-1])
    goal = np.array(s.goal_pose.to_vector())
    final_error = float(np.hypot(*(truth[-1, :2] - goal[:2])))
    final_heading_error = float(np.degrees(abs(wrap_angle(truth[-1, 2] - goal[2]))))
    tolerance = goal_tolerance(s)
    # The goal is reached when the robot is there — the truth, not the planner's (its estimate's)
    # word: a drifting estimate stops the robot where it believes the goal is.
    at_goal = code == REACHED and final_error <= tolerance
    reached_time = None
    hit = np.nonzero(codes == REACHED)[0]
    if len(hit):
        reached_time = float(t[hit[0]])
    k_min = int(np.argmin(clearance))
    metrics = {
        "reached_goal": at_goal,
        "planner_reached_goal": code == REACHED,
        "goal_tolerance_m": tolerance,
        "collisions": collision_events(clearance),
        "min_clearance_m": float(clearance[k_min]),
        "min_clearance_geometry": nearest[k_min],
        "time_s": reached_time if reached_time is not None else float(context.get_time()),
        "path_length_m": driven_length(t, truth, kidnapped_at),
        "planned_length_m": (float(plan.first_plan_length)
                             if math.isfinite(plan.first_plan_length) else None),
        "replans": int(plan.replans),
        # the times the robot stood waiting for a blocked way, and how long in all [s]
        "waits": int(plan.waits),
        "waited_s": float(plan.waited_by(context.get_time())),
        "first_plan": [[round(float(x), 3), round(float(y), 3)] for x, y in plan.first_plan_points],
        "final_position_error_m": final_error,
        "final_heading_error_deg": final_heading_error,
        "planner": STATUS_NAMES[code],
        "message": plan.message,
        "field_active_fraction": float(np.mean(FieldStatus(*series["field_status"].T).active
                                               > 0.5)),
    }
    metrics["time_limit_s"] = (min(clock.deadline, s.simulation_duration) if clock is not None
                               else s.simulation_duration)
    if code == REACHED and not at_goal:
        metrics["failure"] = (f"the planner took the goal for reached, but the robot stands "
                              f"{final_error:.2f} m from it (the tolerance "
                              f"{tolerance:.2f} m): the estimate was off")
    elif code == FAILED:
        metrics["failure"] = plan.message or "no path to the goal"
    elif code != REACHED and clock is not None and clock.expired:
        metrics["failure"] = (f"the goal was not reached in the route's time, "
                              f"{clock.deadline:.0f} s")
    elif code != REACHED:
        metrics["failure"] = f"the goal was not reached in {s.simulation_duration:g} s"
    run = {"t": t, "truth": truth, "series": series, "clearance": clearance, "plan": plan,
           "grid": grid, "metrics": metrics, "scenario": s, "ekf_state": ekf_state,
           "kidnapped_at": kidnapped_at,
           "matches": matches.records if matches is not None else None,
           "diagram_svg": drawing}
    if bag_loggers is not None:
        run["bag"] = {name: logger.records for name, logger in bag_loggers.items()}
        run["point_cloud"] = loop.navigation.GetOutputPort("point_cloud").Eval(nav_context)
    if "people.state" in series:
        from mssr_drake.systems.station.people_math import clearances

        # each person's (x, y) at the logged times, and the robot's gap to the nearest one
        states = series["people.state"].reshape(len(t), -1, 4)
        run["people"] = states[:, :, :2]
        footprint = load_robot_geometry().footprint_radius
        run["people_clearance"] = clearances(truth[:, :2], footprint, run["people"],
                                             s.people.radius)
        moving = np.hypot(states[:, :, 2], states[:, :, 3]) > PERSON_MOVING
        moving_gap = clearances(truth[:, :2], footprint,
                                np.where(moving[..., None], run["people"], np.inf),
                                s.people.radius)
        people = people_metrics(t, truth, run["people"], run["people_clearance"], s)
        people["closest_moving_m"] = float(moving_gap.min()) if len(moving_gap) else math.inf
        metrics["collisions"] += people.pop("collisions_with_people")
        people["waits"], people["waited_s"] = metrics["waits"], metrics["waited_s"]
        metrics["people"] = people
    localization = localization_metrics(run)
    if localization:
        metrics["localization"] = localization
    return run


#: The robot counts as moving into a person above this speed toward it [m/s], the person
#: within 60° of the way it moves (its speed toward them at least MOVING_INTO of its speed):
#: a walker who steps into its flank as it passes is a contact by people.
AT_REST_SPEED = 0.02
MOVING_INTO = 0.5
#: A person counts as moving above this speed [m/s] (``closest_moving_m``).
PERSON_MOVING = 0.05


def people_metrics(t, truth, people_xy, gap, s: Scenario) -> dict:
    """The run against the people walking in it, from ``people_xy`` (T, k, 2) and ``gap``
    (the robot's footprint circle to the nearest person at each time): how many, the
    closest approach, and the contacts in two kinds — the robot moving into a person (its
    velocity toward the person's centre above AT_REST_SPEED and at least MOVING_INTO of its
    speed as the contact begins: ``collisions_with_people``, counted with the walls') and a
    person walking into the robot at rest, or into its side or back as it drives on
    (``contacts_by_people``; of them, ``contacts_while_moving`` those of a robot not at
    rest)."""
    truth = np.asarray(truth, float)
    velocity = np.zeros((len(t), 2))
    if len(t) > 1:
        velocity[1:] = np.diff(truth[:, :2], axis=0) / np.maximum(np.diff(t), 1e-9)[:, None]
    touching = gap < 0
    starts = np.flatnonzero(touching & ~np.concatenate([[False], touching[:-1]]))
    toward = np.zeros(len(starts))
    if len(starts):
        offsets = np.asarray(people_xy, float)[starts] - truth[starts, None, :2]
        nearest = np.argmin(np.hypot(offsets[..., 0], offsets[..., 1]), axis=1)
        u = offsets[np.arange(len(starts)), nearest]
        u /= np.maximum(np.hypot(u[:, 0], u[:, 1]), 1e-9)[:, None]
        toward = np.einsum("ij,ij->i", velocity[starts], u)
    speed = np.hypot(velocity[starts, 0], velocity[starts, 1])
    into = (toward > AT_REST_SPEED) & (toward >= MOVING_INTO * speed)
    moving = speed > AT_REST_SPEED
    k = int(np.argmin(gap)) if len(gap) else 0
    return {"count": s.people.count + len(s.people.routes), "give_way": bool(s.people.give_way),
            "closest_approach_m": float(gap[k]) if len(gap) else math.inf,
            "closest_approach_time_s": float(t[k]) if len(gap) else math.nan,
            "collisions_with_people": int(np.count_nonzero(into)),
            "contacts_by_people": int(np.count_nonzero(~into)),
            "contacts_while_moving": int(np.count_nonzero(~into & moving))}


def _refuse_a_map_that_does_not_fit(s: Scenario, loop, nav_context) -> None:
    """Told where it starts, the localizer lost itself before the first plan: the frames at
    the start do not fit the known map there — its frame is not the world's, or the start is
    not where the robot is. A mistake in the input, refused with one line (the robot was not
    driven on it)."""
    if s.localization.map is None or s.localization.mode != "tracking" \
            or not loop.navigation.HasOutputPort("localization_status"):
        return
    status = LocalizationStatus(*loop.navigation.GetOutputPort("localization_status")
                                .Eval(nav_context).tolist())
    code = PlannerStatus(*loop.navigation.GetOutputPort("planner_status")
                         .Eval(nav_context).tolist()).code
    if int(status.state) == LOST and int(code) == WAITING:
        score = "" if not math.isfinite(status.score) else \
            f" (the last: {100 * status.score:.0f}% of its points on the map's walls)"
        raise ScenarioError(
            f"--map {s.localization.map}: the laser's frames at the start "
            f"({s.initial_pose.x:g}, {s.initial_pose.y:g}) do not fit the map there{score}: is "
            "its origin the world's, and --start where the robot stands? (--localize global "
            "finds the robot without --start)")


def driven_length(t, truth, kidnapped_at=None) -> float:
    """The length driven [m]: the true path's, less the carry of a kidnap."""
    if kidnapped_at is None:
        return path_length(truth)
    k = int(np.searchsorted(t, kidnapped_at, side="right"))
    return path_length(truth[:k]) + path_length(truth[k:])


def goal_tolerance(scenario: Scenario) -> float:
    """How near the goal the robot must truly stand for the goal to be reached [m]: the
    controller's own at-goal band (its position tolerance; twice it for a robot turning onto
    the goal heading, ``final_alignment``)."""
    c = scenario.controller
    return (2.0 if c.final_alignment else 1.0) * c.position_tolerance


def write_navigation_run(run: dict, out: Path, *, name: str, replay: bool = True,
                         title: str | None = None) -> dict:
    """One run's log.csv, trajectory.png (and replay.html) into ``out``; its summary row.
    ``title``: trajectory.png's (by default: the world, the start and the goal)."""
    out.mkdir(parents=True, exist_ok=True)
    t, truth, series = run["t"], run["truth"], run["series"]
    est = series.get("pose_estimate", truth)
    twist = series["twist_command"]
    field = FieldStatus(*series["field_status"].T)
    safety = SafetyStatus(*series["safety_status"].T)
    columns = {
        "t": t, "x": truth[:, 0], "y": truth[:, 1], "theta": truth[:, 2],
        "x_estimate": est[:, 0], "y_estimate": est[:, 1], "theta_estimate": est[:, 2],
        "v": twist[:, 0], "omega": twist[:, 1], "clearance": run["clearance"],
        "planner_status": PlannerStatus(*series["planner_status"].T).code,
        "field_active": field.active, "obstacle_distance": np.minimum(field.distance, 1e6),
        "stop_zone": safety.stop_zone, "watchdog": safety.watchdog,
        "give_way": safety.give_way}
    if "localization_status" in series:
        # the localizer's state (0 tracking, 1 global, 2 ambiguous, 3 lost) and the last
        # frame's match score
        status = LocalizationStatus(*series["localization_status"].T)
        columns.update({"localization_state": status.state, "match_score": status.score})
    if "people" in run:
        # each person's place, and the robot's gap to the nearest one
        for j in range(run["people"].shape[1]):
            columns[f"person_{j}_x"], columns[f"person_{j}_y"] = run["people"][:, j].T
        columns["people_clearance"] = np.minimum(run["people_clearance"], 1e6)
    write_csv(out / "log.csv", columns)
    if title is None:
        s = run["scenario"]
        title = (f"mssr navigate in {Path(s.world).stem}: from {_pose_text(s.initial_pose)} "
                 f"to {_pose_text(s.goal_pose)}")
    plot_runs([(name, run)], out / "trajectory.png", title=title)
    files = ["log.csv", "trajectory.png"]
    if replay:
        from mssr_drake.viz import drive_replay_html

        world = load_world(resolve_world_path(run["scenario"].world))
        size = run["scenario"].people
        people = (run["people"], size.radius, size.height) if "people" in run else None
        drive_replay_html(world, t, truth, out / "replay.html",
                          planned_xy=run["plan"].first_plan_points,
                          height=1.1, people=people)
        files.append("replay.html")
    if run.get("diagram_svg"):
        write_text_atomic(out / "diagram.svg", run["diagram_svg"])
        files.append("diagram.svg")
    row = {"name": name, **run["metrics"], "files": files}
    if "bag" in run:
        from mssr_drake.experiments.bag import write_bag_folder

        row["bag"] = write_bag_folder(run, out, run["scenario"])
        files.append(f"{row['bag']['folder']}/run.mcap")
    return row


def draw_people(ax, people, radius: float) -> None:
    """The people's tracks (``people`` (T, k, 2): thin grey lines) and each one where it
    stood at the end (a circle of its radius)."""
    from matplotlib.patches import Circle

    for k in range(people.shape[1]):
        ax.plot(people[:, k, 0], people[:, k, 1], "-", color="0.55", lw=0.7,
                label="people" if k == 0 else None)
        ax.add_patch(Circle(people[-1, k, :2], radius, fc="0.8", ec="0.4", lw=0.8))


def plot_runs(runs, path: Path, *, title: str) -> Path:
    """Each run's map, plan and trajectories side by side (like fig. 13)."""
    n = len(runs)
    fig, axes = plt.subplots(1, n, figsize=(5.2 * n, 6.2), squeeze=False)
    for ax, (name, run) in zip(axes[0], runs):
        draw_map(ax, run["grid"])
        planner = run["plan"]
        first, last = planner.first_plan_points, planner.plan.points
        if len(first):
            ax.plot(first[:, 0], first[:, 1], "--", color="orange", lw=1.2, label="first plan")
        if len(last) and planner.replans:
            ax.plot(last[:, 0], last[:, 1], "g--", lw=1.2, label="last plan")
        truth = run["truth"]
        collided = run["clearance"] < 0
        ax.plot(truth[:, 0], truth[:, 1], "b-", lw=2, label="driven (true)")
        est = run["series"].get("pose_estimate")
        if est is not None:
            ax.plot(est[:, 0], est[:, 1], "c:", lw=1.2, label="EKF estimate")
        if collided.any():
            ax.plot(truth[collided, 0], truth[collided, 1], "rx", ms=5, label="collision")
        if "people" in run:
            draw_people(ax, run["people"], run["scenario"].people.radius)
        s = run["scenario"]
        world = load_world(resolve_world_path(s.world))
        draw_unmapped_obstacles(ax, world, (s.map.height_band_min, s.map.height_band_max))
        draw_pose(ax, *s.initial_pose.to_vector(), color="k", label="start")
        draw_pose(ax, *s.goal_pose.to_vector(), color="m", label="goal")
        m = run["metrics"]
        collisions = int(m["collisions"])
        ax.set_title(f"{name}: {'reached' if m['reached_goal'] else 'NOT reached'}, "
                     f"{collisions} collision{'' if collisions == 1 else 's'}\n"
                     f"clearance ≥ {100 * m['min_clearance_m']:.0f} cm, {m['time_s']:.1f} s, "
                     f"{m['path_length_m']:.1f} m", fontsize=9)
        lo, hi = world.xy_bounds(0.3)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal")
        ax.set_xlabel("X [m]")
        ax.set_ylabel("Y [m]")
        # below the axes: on them it covered a corner of the map, the goal's as often as not
        # (two columns side by side: three of a panel's width ran into the next panel's)
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=3 if n == 1 else 2,
                  fontsize=6.5, frameon=False)
    fig.suptitle(title)
    return save_figure(fig, path)


def navigation_scenario(*, world=None, start=None, goal=None, map=None, localize=None,
                        scenario_file=None, scenario_name=None, overrides=()) -> Scenario:
    """The scenario of ``mssr navigate``: the named one with the overrides, then ``world``,
    ``start``, ``goal`` (x, y, θ°), the known ``map`` and how to ``localize`` on it; the map
    then covers the world (or the known map, where there is one)."""
    scenario = load_scenario(filename=scenario_file, scenario_name=scenario_name,
                             scenario_text=list(overrides))
    if world is not None:
        scenario.world = str(world)
        scenario.map.origin_x = scenario.map.origin_y = None
    if start is not None:
        scenario.initial_pose.x, scenario.initial_pose.y, scenario.initial_pose.theta_deg = \
            _pose_argument(start, "start")
    if goal is not None:
        scenario.goal_pose.x, scenario.goal_pose.y, scenario.goal_pose.theta_deg = \
            _pose_argument(goal, "goal")
    if map is not None:
        scenario.localization.map = str(map)
    if localize is not None:
        scenario.localization.mode = localize
    check_known_map(scenario)
    if scenario.localization.map is not None and (map is not None or world is not None):
        fit_map_to_known_map(scenario)
    elif world is not None and (scenario.map.origin_x is None or scenario.map.origin_y is None):
        fit_map_to_world(scenario)
    return scenario


#: `--people`: how long the robot waits for a way blocked by what it saw, at least [s], and
#: how much longer than the map takes to forget a person (:func:`people_decay`).
PEOPLE_PATIENCE = 15.0
PEOPLE_PATIENCE_MARGIN = 5.0
#: `--people`: the map forgets a person's returns that beams have passed by since after this
#: long at least [s] (``map.moved_decay``) — with the scanner nodding, after one nod up and
#: down (a standing thing in view is seen again at its height within a nod).
PEOPLE_DECAY = 10.0


def people_decay(scenario: Scenario) -> float:
    """``map.moved_decay`` among people (:func:`with_people`) [s]."""
    scan = scenario.scanner
    nod = 2.0 * scan.sweep_duration if scan.mode == "continuous" else 0.0
    return max(PEOPLE_DECAY, nod)


def with_people(scenario: Scenario, count: int) -> None:
    """``count`` people walking in the world of ``scenario`` (``--people N``), and the
    navigation set for them: the map forgets what walked away (``map.clear_moved``, and
    ``map.moved_decay`` at least :func:`people_decay`), and a way blocked by a person is
    waited for (``navigation.blocked_patience``, at least PEOPLE_PATIENCE and the decay and
    PEOPLE_PATIENCE_MARGIN)."""
    if count is None:
        return
    scenario.people.count = int(count)
    if count:
        m = scenario.map
        m.clear_moved = True
        m.moved_decay = max(m.moved_decay, people_decay(scenario))
        scenario.navigation.blocked_patience = max(
            scenario.navigation.blocked_patience, PEOPLE_PATIENCE,
            m.moved_decay + PEOPLE_PATIENCE_MARGIN)


def run_navigate(out, *, world=None, start=None, goal=None, map=None, localize=None,
                 scenario_file=None, scenario_name=None, overrides=(), people=None,
                 bag: bool = False) -> dict:
    """``mssr navigate``: one run into ``out`` (log.csv, trajectory.png, replay.html,
    summary.json); returns the summary. ``world``: an SDF path or a shipped world's name;
    ``start``, ``goal``: (x [m], y [m], θ [deg]), or the command line's "x,y,theta_deg";
    ``map``: a map_server YAML of the building, ``localize``: "tracking" (told the start) or
    "global"; ``people``: that many people walking in the world (:func:`with_people`);
    ``bag``: the run as a rosbag2 bag too, ``out``/run/ (docs/rosbag.md); the
    scenario as :func:`~mssr_drake.scenario.load_scenario` takes it (``scenario_name``
    default: the command's, "navigate"). A bad value raises
    :class:`~mssr_drake.scenario.ScenarioError` before anything is written."""
    out = Path(out)
    scenario = navigation_scenario(world=world, start=start, goal=goal, map=map,
                                   localize=localize, scenario_file=scenario_file,
                                   scenario_name=scenario_name or DEFAULT_NAVIGATION_SCENARIO,
                                   overrides=overrides)
    with_people(scenario, people)
    if bag:
        from mssr_drake.rosbag import require_rosbags

        require_rosbags()
    run = run_navigation(scenario, bag=bag)  # (a bad start or goal: a ScenarioError, no files)
    row = write_navigation_run(run, out, name="navigate")
    summary = {"command": "navigate", "world": str(scenario.world),
               "start": _pose_dict(scenario.initial_pose), "goal": _pose_dict(scenario.goal_pose),
               **{k: v for k, v in row.items() if k != "name"},
               "world_load_s": load_world(resolve_world_path(scenario.world)).load_seconds}
    write_json(out / "summary.json", summary)
    return summary


def fit_map_to_known_map(scenario: Scenario) -> None:
    """The navigation map of ``scenario`` made to cover its known map (``localization.map``),
    at the navigation map's own resolution."""
    _fit_map(scenario, "known_map")


def fit_map_to_world(scenario: Scenario) -> None:
    """The map of ``scenario`` made to cover its world's bounds plus 1 m (``--world``)."""
    _fit_map(scenario, "world")


def _fit_map(scenario: Scenario, extent: str) -> None:
    """The map's origin and size set to where ``map.extent: extent`` puts it (checked now,
    before a run, and in summary.json as numbers)."""
    from mssr_drake.systems.navigation.builder import map_extent

    scenario.map.origin_x = scenario.map.origin_y = None
    scenario.map.extent = extent
    (scenario.map.origin_x, scenario.map.origin_y, scenario.map.width,
     scenario.map.height) = map_extent(scenario)


def _pose_argument(pose, name: str) -> tuple[float, float, float]:
    """A ``start`` or ``goal`` as a script gives it: (x [m], y [m], θ [deg]) — three numbers,
    or the text "x,y,theta_deg" the command line takes; :class:`ScenarioError` otherwise."""
    values = pose.split(",") if isinstance(pose, str) else pose
    try:
        values = [float(v) for v in values]
    except (TypeError, ValueError):
        values = None
    if values is None or len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise ScenarioError(f"{name}: expected (x [m], y [m], theta [deg]) or "
                            f"'x,y,theta_deg', not {str(pose)[:60]!r}")
    return tuple(values)


def _pose_text(pose) -> str:
    return f"({pose.x:g}, {pose.y:g}, {pose.theta_deg:g}°)"


def _pose_dict(pose) -> dict:
    return {"x": pose.x, "y": pose.y, "theta_deg": pose.theta_deg}


def run_fig13(out, *, scenario_file=None, overrides=(), bag: bool = False) -> dict:
    """Fig. 13–14: the three runs into ``out``/<run>/ and fig13.png, summary.json (``bag``:
    each run as a rosbag2 bag too, ``out``/<run>/run/; docs/rosbag.md)."""
    out = Path(out)
    if bag:
        from mssr_drake.rosbag import require_rosbags

        require_rosbags()
    runs, rows = [], []
    for name, scenario_name in FIG13_RUNS.items():
        scenario = load_scenario(filename=scenario_file, scenario_name=scenario_name,
                                 scenario_text=list(overrides))
        run = run_navigation(scenario, label=f"fig13 {name}", bag=bag)
        folder = name.replace("+", "_")
        row = write_navigation_run(run, out / folder, name=name, replay=name == "arch+obstacle",
                                   title=f"Fig. 13, {name}: {FIG13_MAPS[name]}")
        row["files"] = [f"{folder}/{f}" for f in row["files"]]
        rows.append(row)
        runs.append((name, run))
    figure = plot_runs(runs, out / "fig13.png",
                       title="Fig. 13: navigation on the 2D map of the 3D scan (arch, "
                             "arch+obstacle) and of a 2D scan (arch_2d_only)")
    summary = {"experiment": "fig13", "runs": rows, "figures": [figure.name],
               "replay": "arch_obstacle/replay.html"}
    write_json(out / "summary.json", summary)
    return summary
