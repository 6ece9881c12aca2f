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
from mssr_drake.results import save_figure, write_csv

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
    from mssr_drake.experiments.localization import (DRIVING, estimate_errors,
                                                     odometry_errors_nees, run_localization,
                                                     systematic_errors)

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
    from mssr_drake.experiments.random_worlds import true_obstacle_grid, true_shortest_path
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


def _pair_sample(s, rng):
    """One navigation run between a random pair in ``s.world`` (``navigation.study_pairs``)."""
    from mssr_drake.experiments.navigation import run_navigation
    from mssr_drake.scenario import Pose2d
    from mssr_drake.systems.navigation.builder import initial_grid
    from mssr_drake.world import load_robot_geometry, load_world, resolve_world_path

    geometry = load_robot_geometry()
    world = load_world(resolve_world_path(s.world))
    start, goal, shortest = random_pair(
        world, initial_grid(s), rng,
        robot_radius=geometry.footprint_radius + s.navigation.inflation_margin,
        robot_height=geometry.height)
    s.initial_pose = Pose2d(float(start[0]), float(start[1]), math.degrees(start[2]))
    s.goal_pose = Pose2d(float(goal[0]), float(goal[1]), math.degrees(goal[2]))
    return run_navigation(s)["metrics"], shortest, {
        "start_x": s.initial_pose.x, "start_y": s.initial_pose.y,
        "goal_x": s.goal_pose.x, "goal_y": s.goal_pose.y,
        "straight_m": float(np.hypot(goal[0] - start[0], goal[1] - start[1]))}


def navigation_study(scenario, seed):
    """One navigation run through a random corridor (random_worlds), or between a random
    start/goal pair in the scenario's world (``navigation.study_pairs``), with sensor noise."""
    import tempfile
    from pathlib import Path

    from mssr_drake.experiments.navigation import run_navigation
    from mssr_drake.experiments.random_worlds import (GOAL, LENGTH, START, WIDTH, random_corridor,
                                                      true_shortest_path)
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
        "replans": m["replans"], **(extra or {})}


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


def _localization_study(scenario, seed):
    from mssr_drake.experiments.map_localization import localization_study

    return localization_study(scenario, seed)


def _localization_report(out, records, summary):
    from mssr_drake.experiments.map_localization import localization_report

    return localization_report(out, records, summary)


STUDIES = {s.name: s for s in (
    Study("ekf", ekf_study, "fig. 11's configurations under random noise and odometry errors",
          ekf_report),
    Study("noise", noise_study, "the final error against the noise level", noise_report,
          settings=("noise_level",)),
    Study("navigation", navigation_study, "random corridors, success and path length"),
    Study("localization", _localization_study,
          "random routes on the building's map (--world, --map), ±2% odometry errors: the "
          "localizer against the truth (--global, --kidnap)", _localization_report,
          settings=("global", "kidnap")),
)}
