"""The Monte Carlo studies: each a pure function (scenario, seed) -> metrics per configuration,
run by the engine of :mod:`mssr_drake.analysis.montecarlo`.

- ``ekf``: the fig. 11 configurations under random sensor noise (the diagram's
  seed) and random systematic odometry errors (UMBmark-like radius and
  wheel-base errors): RMSE per configuration, and the fused filter's NEES.
- ``noise``: the controller's final pose error against the measurement noise
  level, fed by the raw measured pose (eq. 21–22) and by the EKF (fig. 10).
- ``navigation``: navigation runs through random corridors
  (:mod:`~mssr_drake.experiments.random_worlds`): success, clearance, path length
  against the shortest.
- ``localization``: random routes in a building localized on its map, with random systematic
  odometry errors, told where they start or not, kidnapped on the way or not: the localizer
  against the truth.

:data:`STUDIES` names them, each with its report (the figures and summary keys of
its own that ``mssr montecarlo`` writes beside the engine's).
"""

import copy
import dataclasses as dc
import math
import typing
from pathlib import Path

import numpy as np

from mssr_drake.analysis.montecarlo import nees_consistency
from mssr_drake.experiments.localization import truth_at_estimate_times
from mssr_drake.experiments.map_localization import SETTLE_S, _percentile, _rms
from mssr_drake.experiments.study_catalog import STUDY_DESCRIPTIONS
from mssr_drake.maps import OCCUPIED, cells_at, read_known_map
from mssr_drake.messages import LOCALIZATION_NAMES, TRACKING, LocalizationStatus
from mssr_drake.numeric import wrap_angle
from mssr_drake.results import save_figure, write_csv
from mssr_drake.systems.navigation.localization_math import UNCONSTRAINED

#: Random systematic odometry errors of the ``ekf`` study (uniform bounds).
RADIUS_ERROR_BOUND = 0.005      # ±0.5 % on each wheel radius
WHEEL_BASE_ERROR_BOUND = 0.02   # ±2 % on the wheel base

#: The noise levels ε of the ``noise`` study: a standard deviation [m and rad], of
#: the raw pose's bounded noise (uniform in ±√3·ε) and of each absolute sensor the EKF
#: fuses.
NOISE_LEVELS = (0.0, 0.02, 0.05, 0.1)


def _seeded(scenario, seed):
    s = copy.deepcopy(scenario)
    rng = np.random.default_rng(seed)
    s.random_seed = int(rng.integers(0, 2**32))
    return s, rng


def ekf_study(scenario, seed):
    """One fig. 11 run with random noise and random systematic odometry errors."""
    from mssr_drake.experiments.localization import (
        DRIVING,
        estimate_errors,
        odometry_errors_nees,
        run_localization,
        systematic_errors,
    )

    s, rng = _seeded(scenario, seed)
    e = s.sensors.encoders
    e.right_wheel_radius_error = float(rng.uniform(-RADIUS_ERROR_BOUND, RADIUS_ERROR_BOUND))
    e.left_wheel_radius_error = float(rng.uniform(-RADIUS_ERROR_BOUND, RADIUS_ERROR_BOUND))
    e.wheel_base_error = float(rng.uniform(-WHEEL_BASE_ERROR_BOUND, WHEEL_BASE_ERROR_BOUND))
    # The estimate starts off by a draw from its own initial uncertainty P₀.
    sp, sh = s.ekf.initial_position_std, math.radians(s.ekf.initial_heading_std_deg)
    s.ekf.initial_estimate_offset = [float(v) for v in rng.normal(0, [sp, sp, sh])]
    run = run_localization(s, log_covariance=True)
    period = 1.0 / s.sensors.encoders.rate_hz
    metrics = {}
    for name, est in run["estimates"].items():
        errors = estimate_errors(run["t"], run["truth"], est, period)
        metrics[name] = {k: errors[k] for k in ("rmse_position_m", "rmse_heading_deg",
                                                "final_position_error_m")}
    nees = run["nees"]
    fused = metrics["odometry+compass+lrf+camera"]
    fused["mean_nees"] = float(np.mean(nees))
    fused["nees_series"] = nees.tolist()          # for the consistency test across samples
    fused["nees_times_s"] = run["nees_times"].tolist()     # (the estimates' times, to plot)
    # The sample's systematic errors, drawn and estimated (lists, so no statistics), and
    # the estimated odometry errors' normalised squared error (χ² with 3 dof if consistent).
    report = systematic_errors(s, run["states"][DRIVING])
    fused["systematic_errors_true"] = [v["true"] for v in report.values()]
    fused["systematic_errors_estimated"] = [v["estimated"] for v in report.values()]
    fused["odometry_errors_nees"] = odometry_errors_nees(s, run["states"][DRIVING])
    return metrics


def noise_study(scenario, seed):
    """The final pose error at each noise level, raw-fed and EKF-fed."""
    from mssr_drake.analysis.metrics import final_pose_error
    from mssr_drake.experiments.pose_control import simulate_pose_control

    s, _ = _seeded(scenario, seed)
    s.stop_at_goal = False
    metrics = {}
    goal = np.asarray(s.goal_pose.to_vector())
    for level in NOISE_LEVELS:
        raw = copy.deepcopy(s)
        raw.world = None
        raw.ekf.enabled = False
        raw.pose_sensor.noise_bound_position = math.sqrt(3) * level   # std ε
        raw.pose_sensor.noise_bound_heading = math.sqrt(3) * level
        log = simulate_pose_control(raw)
        p, h = final_pose_error(log.pose(), goal)
        metrics[f"raw@{level:g}"] = {"noise_level": level, "final_position_error_m": p,
                                     "final_heading_error_deg": h}
        fused = copy.deepcopy(s)
        fused.world = fused.world or "lab"
        fused.ekf.enabled = True
        fused.scanner.mode = "fixed"
        fused.scanner.field_of_view_deg = 180.0
        eps = max(level, 1e-3)   # the sensors' own noise at level 0: a floor, not none
        fused.sensors.compass.noise_std_deg = math.degrees(eps)
        fused.scanner.range_noise_std = eps
        fused.sensors.camera.pixel_noise_std = eps * 208.5   # f ≈ 208.5 px (320 px, 75°)
        fused.ekf.compass_std_deg = max(math.degrees(eps), 0.1)
        fused.ekf.landmark_range_std = max(eps, 0.01)
        fused.ekf.camera_bearing_std_deg = max(math.degrees(eps), 0.1)
        log = simulate_pose_control(fused)
        p, h = final_pose_error(log.pose(), goal)
        metrics[f"ekf@{level:g}"] = {"noise_level": level, "final_position_error_m": p,
                                     "final_heading_error_deg": h}
    return metrics


#: Random start/goal pairs (``navigation.study_pairs``): each at least this far from any
#: obstacle beyond the robot's footprint radius (room to turn in place, and to be placed),
#: the two at least PAIR_DISTANCE apart in a straight line; drawn until a path exists on
#: the true geometry, PAIR_ATTEMPTS times at most.
PAIR_CLEARANCE = 0.15
PAIR_DISTANCE = 5.0
PAIR_ATTEMPTS = 200


def random_pair(world, grid, rng, *, robot_radius: float, robot_height: float):
    """(start pose, goal pose, the true shortest path's length) of a random pair in the
    free space of ``world`` on ``grid``'s cells (see :data:`PAIR_CLEARANCE`), headings
    uniform; ScenarioError when no pair with a path is found."""
    from mssr_drake.experiments.random_worlds import true_shortest_path
    from mssr_drake.scenario import ScenarioError

    occupied, free, xs, ys = _pair_room(world, grid, robot_radius, robot_height)
    for _ in range(PAIR_ATTEMPTS):
        (i, j), (k, m) = free[rng.choice(len(free), 2, replace=False)]
        start, goal = np.array([xs[j], ys[i]]), np.array([xs[m], ys[k]])
        if np.hypot(*(goal - start)) < PAIR_DISTANCE:
            continue
        headings = rng.uniform(-math.pi, math.pi, 2)
        goal_pose = np.array([*goal, headings[1]])
        shortest = true_shortest_path(world, grid, start, goal_pose, robot_radius=robot_radius,
                                      robot_height=robot_height, occupied=occupied)
        if shortest is not None:
            return np.array([*start, headings[0]]), goal_pose, shortest
    raise ScenarioError(f"montecarlo navigation --world: no start/goal pair {PAIR_DISTANCE:g} m "
                        f"apart with a path between in {PAIR_ATTEMPTS} draws")


def _pair_room(world, grid, robot_radius: float, robot_height: float):
    """The world's true obstacles on ``grid`` and the cells (i, j) where a pose may be drawn
    (:data:`PAIR_CLEARANCE`), with the cells' centres: (occupied, free, xs, ys)."""
    from mssr_drake.experiments.random_worlds import true_obstacle_grid
    from mssr_drake.scenario import ScenarioError
    from mssr_drake.systems.navigation.planner_math import dilate

    occupied = true_obstacle_grid(world, grid, robot_height)
    room = dilate(occupied, (robot_radius + PAIR_CLEARANCE) / grid.resolution + 0.5)
    lo, hi = world.xy_bounds()
    xs, ys = grid.cell_centres()
    inside = (xs[None, :] > lo[0]) & (xs[None, :] < hi[0]) \
        & (ys[:, None] > lo[1]) & (ys[:, None] < hi[1])
    free = np.argwhere(~room & inside)
    if len(free) < 2:
        raise ScenarioError("montecarlo navigation --world: no free space to draw poses in")
    return occupied, free, xs, ys


def check_room_for_pairs(s) -> None:
    """Refuses, before a study starts, a world whose free space (where a pose may be drawn)
    spans less than PAIR_DISTANCE: no sample could draw a pair in it."""
    from mssr_drake.scenario import ScenarioError

    _, free, xs, ys = _pair_room(*_pair_place(s))
    x, y = xs[free[:, 1]], ys[free[:, 0]]
    span = math.hypot(x.max() - x.min(), y.max() - y.min())
    if span < PAIR_DISTANCE:
        raise ScenarioError(f"montecarlo --world {s.world}: its free space spans {span:.1f} m, "
                            f"less than the {PAIR_DISTANCE:g} m a start and a goal are drawn "
                            "apart (a larger world, or mssr navigate in this one)")


def _pair_sample(s, rng):
    """One navigation run between a random pair in ``s.world`` (``navigation.study_pairs``),
    the robot's odometry off by systematic errors (:func:`draw_odometry_errors`), localized
    on the building's map where the scenario has one (``localization.map``)."""
    from mssr_drake.experiments.navigation import run_navigation

    shortest, drawn = _draw_sample(s, rng, _pair_place(s))
    start, goal = s.initial_pose, s.goal_pose
    drawn["straight_m"] = float(np.hypot(goal.x - start.x, goal.y - start.y))
    return run_navigation(s)["metrics"], shortest, drawn


def _pair_place(s):
    """Where ``s``'s pairs are drawn: (its world, its grid, the robot's radius with the
    inflation margin, the robot's height)."""
    from mssr_drake.systems.navigation.builder import initial_grid
    from mssr_drake.world import load_robot_geometry, load_world, resolve_world_path

    geometry = load_robot_geometry()
    return (load_world(resolve_world_path(s.world)), initial_grid(s),
            geometry.footprint_radius + s.navigation.inflation_margin, geometry.height)


def _draw_sample(s, rng, place):
    """A sample's draws into ``s``: its odometry errors (:func:`draw_odometry_errors`), then
    its start and goal (:func:`_random_pair_on_map` in ``place``); (the true shortest path,
    the sample's fields for its record: the pair's poses and the errors)."""
    from mssr_drake.scenario import Pose2d

    e = draw_odometry_errors(s, rng)
    start, goal, shortest = _random_pair_on_map(s, rng, place)
    s.initial_pose = Pose2d(float(start[0]), float(start[1]), math.degrees(start[2]))
    s.goal_pose = Pose2d(float(goal[0]), float(goal[1]), math.degrees(goal[2]))
    return shortest, {
        "start_x": s.initial_pose.x, "start_y": s.initial_pose.y,
        "start_theta_deg": s.initial_pose.theta_deg,
        "goal_x": s.goal_pose.x, "goal_y": s.goal_pose.y, "goal_theta_deg": s.goal_pose.theta_deg,
        "right_wheel_radius_error": e.right_wheel_radius_error,
        "left_wheel_radius_error": e.left_wheel_radius_error,
        "wheel_base_error": e.wheel_base_error}


def draw_odometry_errors(s, rng):
    """Each wheel's radius and the wheel base of ``s`` off by a uniform draw within
    ±ODOMETRY_ERROR_BOUND, and the EKF told that range (its encoders' settings returned)."""
    e = s.sensors.encoders
    bound = ODOMETRY_ERROR_BOUND
    e.right_wheel_radius_error, e.left_wheel_radius_error, e.wheel_base_error = (
        float(v) for v in rng.uniform(-bound, bound, 3))
    s.ekf.wheel_radius_error_std = s.ekf.wheel_base_error_std = bound / math.sqrt(3)
    return e


def _random_pair_on_map(s, rng, place):
    """A random start/goal pair in ``place`` (:func:`_pair_place`; :func:`random_pair`), and
    where the scenario has a known map, neither on a wall of the map: (start, goal, the true
    shortest path)."""
    world, grid, radius, height = place
    known = read_known_map(s.localization.map) if s.localization.map is not None else None
    for _ in range(PAIR_ATTEMPTS):          # free in the building, and not a wall on its map
        start, goal, shortest = random_pair(world, grid, rng, robot_radius=radius,
                                            robot_height=height)
        if known is None or not np.any(
                cells_at(known, np.array([start[:2], goal[:2]])) == OCCUPIED):
            break
    return start, goal, shortest


def navigation_study(scenario, seed):
    """One navigation run through a random corridor (random_worlds), or between a random
    start/goal pair in the scenario's world (``navigation.study_pairs``), with sensor noise."""
    import tempfile
    from pathlib import Path

    from mssr_drake.experiments.navigation import run_navigation
    from mssr_drake.experiments.random_worlds import (
        GOAL,
        LENGTH,
        START,
        WIDTH,
        random_corridor,
        true_shortest_path,
    )
    from mssr_drake.scenario import Pose2d
    from mssr_drake.systems.navigation.builder import initial_grid
    from mssr_drake.world import load_robot_geometry, load_world

    s, rng = _seeded(scenario, seed)
    if s.navigation.study_pairs:
        m, shortest, pair = _pair_sample(s, rng)
        return {"navigation": _navigation_metrics(m, shortest, pair)}
    text = random_corridor(rng)
    s.initial_pose, s.goal_pose = Pose2d(*START), Pose2d(*GOAL)
    s.map.origin_x, s.map.origin_y = -WIDTH / 2 - 0.5, -2.0
    s.map.width, s.map.height = WIDTH + 1.0, LENGTH + 1.0
    with tempfile.TemporaryDirectory(prefix="mssr_world_") as folder:
        path = Path(folder) / "random_corridor.sdf"
        path.write_text(text)
        s.world = str(path)
        geometry = load_robot_geometry()
        shortest = true_shortest_path(load_world(path), initial_grid(s), START[:2],
                                      np.asarray(s.goal_pose.to_vector()),
                                      robot_radius=geometry.footprint_radius
                                      + s.navigation.inflation_margin,
                                      robot_height=geometry.height)
        m = run_navigation(s)["metrics"]
    return {"navigation": _navigation_metrics(m, shortest)}


def _navigation_metrics(m: dict, shortest, extra=None) -> dict:
    """A navigation sample's metrics from its run's (``shortest``: the true shortest path's
    length, None where none exists)."""
    exists = shortest is not None
    reached = bool(m["reached_goal"])
    return {
        "path_exists": exists,
        # where a path exists: at the goal without a collision; where none: the planner
        # reporting that there is none (not a time-out), without a collision
        "success": (reached and m["collisions"] == 0) if exists
        else (m["planner"] == "no path to the goal" and m["collisions"] == 0),
        "reached_goal": reached, "collisions": m["collisions"],
        "min_clearance_m": m["min_clearance_m"], "time_s": m["time_s"],
        "path_length_m": m["path_length_m"],
        "shortest_path_m": shortest if exists else math.nan,
        "path_ratio": m["path_length_m"] / shortest if exists and reached else math.nan,
        "replans": m["replans"], **people_figures(m), **(extra or {})}


def people_figures(m: dict) -> dict:
    """A run's figures among people (none without them): the closest approach to a person
    and the contacts by people (a person walking into the robot at rest, or into its side
    or back as it drives: ``contacts_while_moving``; the robot moving into one is in
    ``collisions``)."""
    people = m.get("people")
    if not people:
        return {}
    return {"people": people["count"], "closest_person_m": people["closest_approach_m"],
            "closest_moving_person_m": people.get("closest_moving_m", math.nan),
            "contacts_by_people": people["contacts_by_people"],
            "contacts_while_moving": people["contacts_while_moving"],
            "waits": people["waits"], "waited_s": people["waited_s"]}


# ---------------------------------------------------------------------------
# The localization study

#: Each sample's systematic odometry errors: each wheel's radius and the wheel base off by a
#: uniform draw within ±ODOMETRY_ERROR_BOUND (UMBmark's class: an uncalibrated robot's tyres
#: and wheel base, Borenstein & Feng 1996, measure 1–3 %), and the EKF told that range as its
#: prior (σ = bound/√3), as a user who knows their robot's class would set it.
ODOMETRY_ERROR_BOUND = 0.02
#: A kidnap: at a time drawn in KIDNAP_TIME [s] (the robot on its way), carried to a free pose
#: KIDNAP_DISTANCE [m] away, any heading, without being told.
KIDNAP_TIME = (18.0, 30.0)
KIDNAP_DISTANCE = (5.0, 20.0)
#: The floors' thresholds: localized within 0.2 m and 5°; a pose held while tracking farther
#: than 0.5 m from the truth is a confident wrong one.
LOCALIZED_M, LOCALIZED_DEG, WRONG_M = 0.2, 5.0, 0.5
#: The two-sided 95 % interval of χ² with 1, 2 and 3 degrees of freedom.
CHI2_95 = {1: (0.000982, 5.0239), 2: (0.0506, 7.3778), 3: (0.2158, 9.3484)}
#: The errors kept per sample (at this period [s]), to pool the study's percentiles.
KEEP_PERIOD = 1.0


def localization_study(scenario, seed):
    """One navigation run between a random pair of the known map's world, with systematic
    odometry errors within ±ODOMETRY_ERROR_BOUND, tracking from the start told, or (mode
    ``global``) not told where it starts, and (``localization.study_kidnap``) kidnapped on
    the way; the localizer's figures against the truth."""
    from mssr_drake.experiments.navigation import run_navigation
    from mssr_drake.experiments.random_worlds import true_obstacle_grid
    from mssr_drake.systems.navigation.planner_math import dilate
    from mssr_drake.systems.station.builder import scanner_systematic_bias

    s, rng = _seeded(scenario, seed)
    world, grid, radius, height = place = _pair_place(s)
    shortest, drawn = _draw_sample(s, rng, place)
    kidnap = None
    if s.localization.study_kidnap:
        occupied = true_obstacle_grid(world, grid, height)
        room = ~dilate(occupied, (radius + 0.15) / grid.resolution + 0.5)
        xs, ys = grid.cell_centres()
        cells = np.argwhere(room)
        centres = np.column_stack([xs[cells[:, 1]], ys[cells[:, 0]]])
        t_k = float(rng.uniform(*KIDNAP_TIME))
        draw = rng.random(2)

        def carried(pose):
            d = np.hypot(*(centres - np.asarray(pose)[:2]).T)
            pick = np.flatnonzero((d >= KIDNAP_DISTANCE[0]) & (d <= KIDNAP_DISTANCE[1]))
            if not len(pick):
                return np.asarray(pose)
            c = centres[pick[int(draw[0] * len(pick))]]
            return np.array([c[0], c[1], -math.pi + 2 * math.pi * draw[1]])

        kidnap = (t_k, carried)
    run = run_navigation(s, kidnap=kidnap, log_matches=True)
    m = run["metrics"]
    out = sample_figures(run, bias=scanner_systematic_bias(s))
    out.update({
        "global": s.localization.mode == "global", "kidnap": s.localization.study_kidnap,
        "reached_goal": bool(m["reached_goal"]), "collisions": m["collisions"],
        "final_position_error_m": m["final_position_error_m"], "time_s": m["time_s"],
        "path_length_m": m["path_length_m"], "shortest_path_m": shortest, **drawn,
        **people_figures(m)})
    return {"localization": out}


def _errors(run):
    """(times, position errors [m], heading errors [deg], localizer states) of the estimate
    against the truth at the estimate's times."""
    s = run["scenario"]
    t, truth = run["t"], run["truth"]
    period = 1.0 / s.sensors.encoders.rate_hz
    keep, tv, true_at = truth_at_estimate_times(t, truth, period)
    est = run["series"]["pose_estimate"][keep]
    position = np.hypot(est[:, 0] - true_at[:, 0], est[:, 1] - true_at[:, 1])
    heading = np.degrees(np.abs(wrap_angle(est[:, 2] - true_at[:, 2])))
    status = LocalizationStatus(*run["series"]["localization_status"][keep].T)
    return tv, position, heading, np.asarray(status.state, int), np.asarray(
        status.relocalizations, int)


def sample_figures(run, *, bias: float) -> dict:
    """One run's localization figures for the study (see :func:`localization_study`)."""
    s = run["scenario"]
    tv, position, heading, state, relocs = _errors(run)
    tracking = state == TRACKING
    settling = np.zeros(len(tv), bool)
    for k in np.flatnonzero(np.diff(relocs) > 0) + 1:
        settling |= (tv >= tv[k]) & (tv < tv[k] + SETTLE_S)
    kidnapped = run.get("kidnapped_at")
    out = {}
    # Between a kidnap and the localizer's noticing it the estimate is wrong and says
    # tracking: that is the detection's time (judged apart), not a confident wrong pose.
    blind = np.zeros(len(tv), bool)
    if kidnapped is not None:
        after = tv >= kidnapped
        noticed = np.flatnonzero(after & ~tracking)
        t_noticed = tv[noticed[0]] if len(noticed) else np.inf
        blind = after & (tv < t_noticed)
        relocalized = np.flatnonzero((tv >= t_noticed) & tracking & ~settling
                                     & (position < LOCALIZED_M) & (heading < LOCALIZED_DEG))
        out.update({"kidnapped_at_s": kidnapped,
                    "kidnap_detected_s": float(t_noticed - kidnapped) if len(noticed) else math.nan,
                    "kidnap_relocalized_s": (float(tv[relocalized[0]] - kidnapped)
                                             if len(relocalized) else math.nan)})
        out["kidnap_detected_in_2s"] = bool(out["kidnap_detected_s"] <= 2.0)
        out["kidnap_relocalized_in_15s"] = bool(out["kidnap_relocalized_s"] <= 15.0)
    judged = tracking & ~settling & ~blind
    p, h = position[judged], heading[judged]
    first_frame = s.scanner.sweep_start_time if s.scanner.mode != "fixed" else 0.0
    localized = np.flatnonzero(tracking & ~settling & (position < LOCALIZED_M)
                               & (heading < LOCALIZED_DEG) & (tv >= first_frame))
    t_loc = float(tv[localized[0]]) if len(localized) else math.nan
    driven = math.nan
    if len(localized):
        k = int(np.searchsorted(run["t"], t_loc, side="right"))
        driven = float(np.sum(np.hypot(*np.diff(run["truth"][:k, :2], axis=0).T)))
    keep = np.unique(np.round(tv[judged] / KEEP_PERIOD).astype(np.int64), return_index=True)[1]
    out.update({
        "position_rms_m": _rms(p), "position_p95_m": _percentile(p, 95),
        "position_max_m": float(p.max()) if len(p) else math.nan,
        "heading_rms_deg": _rms(h), "heading_max_deg": float(h.max()) if len(h) else math.nan,
        "confident_wrong": bool(np.any(p > WRONG_M)),
        "time_to_localize_s": (t_loc - first_frame) if len(localized) else math.nan,
        "driven_to_localize_m": driven,
        "localized_in_time": bool(len(localized) and (t_loc - first_frame <= 10.0
                                                      or driven <= 5.0)),
        "final_state": LOCALIZATION_NAMES[int(state[-1])],
        "losses": int(np.count_nonzero((state[1:] == 3) & (state[:-1] != 3))),
        "relocalizations": int(relocs[-1]),
        "position_errors_m": p[keep].tolist(), "heading_errors_deg": h[keep].tolist()})
    out.update(match_consistency(run, bias=bias))
    cov = run["series"].get("ekf.covariance")
    if cov is not None:
        # the EKF's pose NEES where it tracks (χ²(3) if its covariance is right)
        period = 1.0 / s.sensors.encoders.rate_hz
        keep, _, true_at = truth_at_estimate_times(run["t"], run["truth"], period)
        e = run["series"]["pose_estimate"][keep] - true_at
        e[:, 2] = wrap_angle(e[:, 2])
        P = cov[keep].reshape(-1, 3, 3)[judged]
        nees = np.einsum("ni,ni->n", e[judged], np.linalg.solve(P, e[judged][..., None])[..., 0])
        out["ekf_nees_mean"] = float(np.mean(nees)) if len(nees) else math.nan
        out["ekf_nees_inside95"] = (float(np.mean((nees >= 0.2158) & (nees <= 9.3484)))
                                    if len(nees) else math.nan)
    return out


def match_consistency(run, *, bias: float) -> dict:
    """The localizer's matches against the truth: each one's NEES (z − x − S·b)ᵀ R⁻¹ (…)
    with the true pose x at the frame's time and the scanner's true range bias b (χ² with 3
    degrees of freedom if its covariance is right), while it tracked."""
    matches = run.get("matches") or []
    t, truth = run["t"], run["truth"]
    values = []
    kidnapped = run.get("kidnapped_at")
    heading = np.unwrap(truth[:, 2])
    for m in matches:
        if kidnapped is not None and m.time >= kidnapped - 0.5:
            continue                         # (what came after is judged by the kidnap)
        x = np.array([np.interp(m.time, t, truth[:, 0]), np.interp(m.time, t, truth[:, 1]),
                      np.interp(m.time, t, heading)])
        e = np.asarray(m.pose) - x - np.asarray(m.range_bias_sensitivity) * bias
        e[2] = wrap_angle(e[2])
        # over the directions the match measures (those it leaves unconstrained say nothing)
        lam, V = np.linalg.eigh(m.covariance)
        measured = lam < 0.1 * UNCONSTRAINED
        z = (V.T @ e)[measured] / np.sqrt(lam[measured])
        if len(z):
            values.append((float(z @ z), int(len(z))))
    if not values:
        return {"matches": 0, "match_nees_per_dof": math.nan, "match_nees_inside95": math.nan}
    nees = np.array([v for v, _ in values])
    dof = np.array([k for _, k in values])
    inside = [CHI2_95[k][0] <= v <= CHI2_95[k][1] for v, k in values]
    return {"matches": int(len(values)), "match_nees_per_dof": float(nees.sum() / dof.sum()),
            "match_nees_inside95": float(np.mean(inside)),
            "match_unconstrained_share": float(np.mean(dof < 3))}


def localization_report(out, records: list[dict], summary: dict) -> list:
    """The study's pooled figures (``localization`` in the summary) and errors.png."""
    from mssr_drake.plotting import plt

    ok = [r["metrics"]["localization"] for r in records
          if r["error"] is None and "localization" in r["metrics"]]
    if not ok:
        return []
    p = np.concatenate([np.asarray(r["position_errors_m"], float) for r in ok])
    h = np.concatenate([np.asarray(r["heading_errors_deg"], float) for r in ok])
    n = len(ok)

    def share(key):
        values = [r[key] for r in ok if key in r]
        return float(np.mean(values)) if values else None

    pooled = {
        "samples": n,
        "position_rms_m": _rms(p), "position_p95_m": _percentile(p, 95),
        "position_max_m": float(max(r["position_max_m"] for r in ok
                                    if np.isfinite(r["position_max_m"])))
        if any(np.isfinite(r["position_max_m"]) for r in ok) else None,
        "heading_rms_deg": _rms(h),
        "worst_sample_position_rms_m": float(np.nanmax([r["position_rms_m"] for r in ok])),
        "confident_wrong": int(sum(r["confident_wrong"] for r in ok)),
        "reached_goal": share("reached_goal"),
        "localized_in_time": share("localized_in_time") if ok[0]["global"] else None,
        "kidnap_detected_in_2s": share("kidnap_detected_in_2s"),
        "kidnap_relocalized_in_15s": share("kidnap_relocalized_in_15s"),
        "match_nees_per_dof": float(np.nansum([r["match_nees_per_dof"] * r["matches"]
                                                for r in ok])
                                    / max(sum(r["matches"] for r in ok), 1)),
        "ekf_nees_mean": float(np.nanmean([r.get("ekf_nees_mean", math.nan) for r in ok])),
        "match_nees_inside95": float(np.nansum([r["match_nees_inside95"] * r["matches"]
                                                for r in ok])
                                     / max(sum(r["matches"] for r in ok), 1)),
        "final_states": {name: sum(r["final_state"] == name for r in ok)
                         for name in LOCALIZATION_NAMES.values()},
        "collisions": int(sum(r["collisions"] for r in ok)),
    }
    if "people" in ok[0]:
        pooled["closest_person_m"] = float(min(r["closest_person_m"] for r in ok))
        pooled["closest_moving_person_m"] = float(min(r.get("closest_moving_person_m", math.inf)
                                                      for r in ok))
        pooled["contacts_by_people"] = int(sum(r["contacts_by_people"] for r in ok))
        pooled["contacts_while_moving"] = int(sum(r.get("contacts_while_moving", 0) for r in ok))
        pooled["waits"] = int(sum(r.get("waits", 0) for r in ok))
    # the matches' covariance right (the EKF study's rule: 90% of the NEES in their two-sided
    # 95% band, the matches of a run being correlated)
    inside = pooled["match_nees_inside95"]
    pooled["match_consistent"] = bool(np.isfinite(inside) and inside >= 0.9)
    summary["localization"] = pooled
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    axes[0].hist(100 * p, bins=50, color="tab:blue")
    axes[0].set_xlabel("position error while tracking [cm]")
    axes[0].set_ylabel("samples (1 per second of each run)")
    axes[0].set_title(f"RMS {100 * pooled['position_rms_m']:.2f} cm, p95 "
                      f"{100 * pooled['position_p95_m']:.2f} cm over {n} runs")
    axes[1].hist(h, bins=50, color="tab:orange")
    axes[1].set_xlabel("heading error while tracking [deg]")
    axes[1].set_ylabel("samples (1 per second of each run)")
    axes[1].set_title(f"RMS {pooled['heading_rms_deg']:.2f}°")
    fig.suptitle("mssr montecarlo localization: the estimate against the truth")
    return [save_figure(fig, out / "errors.png")]


# ---------------------------------------------------------------------------
# The studies' own reports


#: The fused configuration, whose consistency the ekf study's report tests.
FUSED = "odometry+compass+lrf+camera"


def ekf_report(out: Path, records: list[dict], summary: dict) -> list[Path]:
    """The fused filter's NEES consistency over the samples: ``consistency`` in the summary,
    nees.csv and nees.png."""
    from mssr_drake.plotting import plt

    figures = []
    consistency = nees_consistency(records, FUSED)
    if consistency:
        series = consistency.pop("anees_series")
        summary["consistency"] = consistency
        lo, hi = consistency["band95"]
        times = next(r["metrics"][FUSED]["nees_times_s"] for r in records
                     if r["error"] is None and "nees_times_s" in r["metrics"].get(FUSED, {}))
        t = np.asarray(times[:len(series)], float)
        write_csv(out / "nees.csv", {"step": np.arange(len(series)), "t": t,
                                     "average_nees": series,
                                     "band95_low": np.full(len(series), lo),
                                     "band95_high": np.full(len(series), hi)})
        fig, ax = plt.subplots(figsize=(9, 4))
        ax.plot(t, series, label="average NEES over the samples")
        for k, bound in enumerate(consistency["band95"]):
            ax.axhline(bound, color="k", ls="--", lw=1,
                       label="two-sided 95% χ² band" if k == 0 else None)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("average NEES (pose, 3 dof) [-]")
        ax.set_title(f"Fused EKF consistency over {consistency['samples']} samples "
                     f"(95% band dashed)")
        ax.legend()
        figures.append(save_figure(fig, out / "nees.png"))
    return figures


def noise_report(out: Path, records: list[dict], summary: dict) -> list[Path]:
    """noise_vs_error.png: the final error against the noise level, raw-fed and EKF-fed."""
    from mssr_drake.plotting import plt

    figures = []
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for feed, style in (("raw", "o-"), ("ekf", "s-")):
        names = sorted((c for c in summary["configs"] if c.startswith(feed + "@")),
                       key=lambda c: float(c.split("@")[1]))
        levels = [float(c.split("@")[1]) for c in names]
        for ax, metric in zip(axes, ("final_position_error_m", "final_heading_error_deg")):
            stats = [summary["configs"][c][metric] for c in names]
            means = np.array([st["mean"] for st in stats], float)
            half = np.array([(st["ci95"][1] - st["mean"]) if st["ci95"][1] is not None
                             else 0.0 for st in stats], float)
            ax.errorbar(levels, means, yerr=half, fmt=style, capsize=3,
                        label=("fed the raw pose" if feed == "raw"
                               else "fed the EKF estimate") + " (mean, 95% CI)")
            ax.set_xlabel("noise level ε (standard deviation) [m, rad]")
            ax.set_ylabel({"final_position_error_m": "final position error [m]",
                           "final_heading_error_deg": "final heading error [deg]"}[metric])
            ax.grid(True, alpha=0.3)
    axes[0].legend()
    fig.suptitle("The controller's final error against the measurement noise (fig. 10)")
    figures.append(save_figure(fig, out / "noise_vs_error.png"))
    return figures


@dc.dataclass(frozen=True)
class Study:
    """A Monte Carlo study: its sample function, its report, and what it studies."""

    name: str
    sample: typing.Callable          # (scenario, seed) -> {configuration: {metric: value}}
    description: str
    report: typing.Callable | None = None   # (out, records, summary) -> [figure paths]
    #: metrics that are a configuration's setting, not an outcome (no distribution to draw)
    settings: tuple = ()
    #: (scenario) -> the Diagram a sample runs (its drawing is the study's diagram.svg);
    #: None: the closed loop of the scenario as it is
    loop: typing.Callable | None = None

    def draw(self, scenario) -> str:
        """The diagram a sample of this study runs, drawn (diagram.svg)."""
        from mssr_drake.diagram import MakeClosedLoop
        from mssr_drake.diagram_svg import diagram_svg

        diagram = (self.loop(scenario) if self.loop is not None
                   else MakeClosedLoop(scenario).diagram)
        return diagram_svg(diagram, title=f"mssr montecarlo {self.name}: a sample's diagram")


def _localization_diagram(scenario):
    from mssr_drake.experiments.localization import localization_loop

    return localization_loop(scenario, log_covariance=True)[1].diagram


def _navigation_diagram(scenario):
    from mssr_drake.diagram import MakeClosedLoop

    s = copy.deepcopy(scenario)
    s.navigation.enabled = True             # (as run_navigation runs it)
    return MakeClosedLoop(s).diagram


STUDIES = {s.name: s for s in (
    Study("ekf", ekf_study, STUDY_DESCRIPTIONS["ekf"], ekf_report, loop=_localization_diagram),
    Study("noise", noise_study, STUDY_DESCRIPTIONS["noise"], noise_report,
          settings=("noise_level",)),
    Study("navigation", navigation_study, STUDY_DESCRIPTIONS["navigation"],
          loop=_navigation_diagram),
    Study("localization", localization_study, STUDY_DESCRIPTIONS["localization"],
          localization_report, settings=("global", "kidnap"), loop=_navigation_diagram),
)}
assert list(STUDIES) == list(STUDY_DESCRIPTIONS)      # (the catalog names them all, in order)
