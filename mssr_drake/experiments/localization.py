"""Fig. 11 (§6): the estimated trajectory of each EKF configuration on the same run.

One run through the lab along waypoints (scenario ``fig11``); the full
fusion feeds the controller, and the other configurations run beside it on
the very same measurements. Each estimate is compared with the ground truth
at the time it is of (``EkfState.time_valid``: half an encoder period after
the encoders, see :class:`~mssr_drake.systems.navigation.ekf.Ekf`).
"""

import copy
from pathlib import Path

import numpy as np

from mssr_drake.diagram import advance, build_closed_loop, make_simulator
from mssr_drake.diagram_svg import diagram_svg
from mssr_drake.numeric import rmse, wrap_angle
from mssr_drake.plotting import plt
from mssr_drake.raycast import BOX, CYLINDER, SPHERE
from mssr_drake.results import save_figure, write_csv, write_json, write_text_atomic
from mssr_drake.scenario import EkfParams, Scenario, load_scenario
from mssr_drake.world import World, load_world, resolve_world_path

#: The configurations of fig. 11, from odometry alone to the full fusion.
CONFIGURATIONS = {
    "odometry": dict(use_compass=False, use_laser_landmarks=False, use_camera=False),
    "odometry+compass": dict(use_compass=True, use_laser_landmarks=False, use_camera=False),
    "odometry+compass+lrf": dict(use_compass=True, use_laser_landmarks=True, use_camera=False),
    "odometry+compass+lrf+camera": dict(use_compass=True, use_laser_landmarks=True,
                                        use_camera=True),
}
DRIVING = "odometry+compass+lrf+camera"


def configuration(base: EkfParams, name: str) -> EkfParams:
    params = copy.deepcopy(base)
    params.enabled = True
    for key, value in CONFIGURATIONS[name].items():
        setattr(params, key, value)
    return params


def ekf_valid_times(t, period):
    """The time each logged estimate is of: a log at t holds the update at or before t,
    made at (n + ½)·period and valid half a period earlier."""
    t = np.asarray(t, float)
    n = np.floor((t - period / 2) / period + 1e-9)
    return np.where(n >= 0, n * period, np.nan)


def localization_loop(scenario: Scenario, *, log_covariance: bool = False):
    """(the scenario with the driving configuration's EKF, the closed loop with every other
    configuration's EKF beside it and their loggers) of :func:`run_localization`."""
    scenario = copy.deepcopy(scenario)
    scenario.ekf = configuration(scenario.ekf, DRIVING)
    extra = {name: configuration(scenario.ekf, name) for name in CONFIGURATIONS if name != DRIVING}
    logs = ["pose_estimate"] + [f"ekf.{name}.pose_estimate" for name in extra] + ["waypoint_index"]
    if log_covariance:
        logs.append("ekf.covariance")
    return scenario, build_closed_loop(scenario, extra_ekfs=extra, extra_logs=logs)


def run_localization(scenario: Scenario, *, log_covariance: bool = False,
                     label: str = "localization"):
    """Runs ``scenario`` with every configuration; returns the logs as a dict: ``t``, ``truth``
    (N, 3), ``estimates`` {name: (N, 3)}, ``states``, ``diagram_svg`` (the loop drawn), and
    with ``log_covariance`` the driving filter's ``nees`` at every logged estimate (against
    the truth at its time)."""
    scenario, loop = localization_loop(scenario, log_covariance=log_covariance)
    drawing = diagram_svg(loop.diagram, title=f"mssr {label}")
    simulator = make_simulator(scenario, loop)
    advance(simulator, scenario.simulation_duration, label=label)
    context = simulator.get_context()
    truth_log = loop.loggers["ground_truth.pose"].FindLog(context)
    t = truth_log.sample_times().copy()
    truth = truth_log.data().T.copy()
    estimates = {}
    for name in CONFIGURATIONS:
        port = "pose_estimate" if name == DRIVING else f"ekf.{name}.pose_estimate"
        estimates[name] = loop.loggers[port].FindLog(context).data().T.copy()
    nav_context = loop.navigation.GetMyContextFromRoot(context)
    states = {name: loop.navigation.GetOutputPort(
        "ekf.state" if name == DRIVING else f"ekf.{name}.state").Eval(nav_context)
        for name in CONFIGURATIONS}
    status = loop.navigation.GetOutputPort("controller_status").Eval(nav_context)
    result = {"t": t, "truth": truth, "estimates": estimates, "states": states,
              "reached_goal": bool(status[0] > 0.5), "end_time": context.get_time(),
              "diagram_svg": drawing}
    if log_covariance:
        period = 1.0 / scenario.sensors.encoders.rate_hz
        P = loop.loggers["ekf.covariance"].FindLog(context).data().T.reshape(-1, 3, 3)
        result["nees"] = nees_series(t, truth, estimates[DRIVING], P, period)
        result["nees_times"] = truth_at_estimate_times(t, truth, period)[1]   # (their times)
    return result


#: The systematic errors the EKF estimates (ekf_math's augmented state), in its order.
SYSTEMATIC_ERRORS = ("right_wheel_radius_error", "left_wheel_radius_error", "wheel_base_error",
                     "laser_range_bias_m")


def systematic_errors(scenario: Scenario, state) -> dict:
    """The run's systematic errors: the simulated ones, the EKF's final estimate of each and
    its standard deviation."""
    from mssr_drake.systems.station.builder import scanner_systematic_bias

    e = scenario.sensors.encoders
    true = (e.right_wheel_radius_error, e.left_wheel_radius_error, e.wheel_base_error,
            scanner_systematic_bias(scenario))
    std = np.sqrt(np.diag(state.P)[3:])
    return {name: {"true": float(t), "estimated": float(x), "std": float(sd)}
            for name, t, x, sd in zip(SYSTEMATIC_ERRORS, true, state.x[3:], std)}


def odometry_errors_nees(scenario: Scenario, state) -> float:
    """The estimated wheel errors' normalised squared error eᵀ P⁻¹ e (their 3×3 block of P;
    χ² with 3 degrees of freedom if the filter is consistent), over the errors estimated."""
    report = systematic_errors(scenario, state)
    names = SYSTEMATIC_ERRORS[:3]
    e = np.array([report[n]["estimated"] - report[n]["true"] for n in names])
    P = state.P[3:6, 3:6]
    keep = np.diag(P) > 0
    if not keep.any():
        return float("nan")
    return float(e[keep] @ np.linalg.solve(P[np.ix_(keep, keep)], e[keep]))


def truth_at_estimate_times(t, truth, period):
    """The logged estimates that are of a time (:func:`ekf_valid_times`: ``keep``), those
    times, and the true pose then (interpolated in the log; the plant's θ is continuous)."""
    valid = ekf_valid_times(t, period)
    keep = np.isfinite(valid)
    tv = valid[keep]
    return keep, tv, np.column_stack([np.interp(tv, t, truth[:, k]) for k in range(3)])


def nees_series(t, truth, estimate, P, period):
    """eᵀ P⁻¹ e of each logged estimate, e against the truth at the estimate's time."""
    keep, _, true_at = truth_at_estimate_times(t, truth, period)
    e = estimate[keep] - true_at
    e[:, 2] = wrap_angle(e[:, 2])
    return np.einsum("ni,ni->n", e, np.linalg.solve(P[keep], e[..., None])[..., 0])


def errors_against_truth(t, truth, estimate, period):
    """Position and heading errors of logged estimates against the truth at their times."""
    keep, tv, true_at = truth_at_estimate_times(t, truth, period)
    est = estimate[keep]
    position = np.hypot(est[:, 0] - true_at[:, 0], est[:, 1] - true_at[:, 1])
    heading = np.abs(wrap_angle(est[:, 2] - true_at[:, 2]))
    return tv, position, heading


def estimate_errors(t, truth, estimate, period) -> dict:
    """The figures of merit of one filter's logged estimates against the truth at their
    times (:func:`errors_against_truth`): the position and heading RMSE, the final and the
    largest position error."""
    _, position, heading = errors_against_truth(t, truth, estimate, period)
    return {"rmse_position_m": rmse(position),
            "rmse_heading_deg": float(np.degrees(rmse(heading))),
            "final_position_error_m": float(position[-1]),
            "max_position_error_m": float(position.max())}


def draw_world_top(ax, world: World, *, zones=True):
    """The world's primitives seen from above (the floor left out)."""
    from matplotlib.patches import Circle

    from mssr_drake.plotting import LegendOnce, primitive_footprint, primitive_z_range

    prims, once = world.primitives, LegendOnce()
    for b in range(len(prims)):
        if prims.kind[b] not in (BOX, CYLINDER, SPHERE) or primitive_z_range(prims, b)[1] < 0.02:
            continue
        reflective = world.reflective[b]
        ax.add_patch(primitive_footprint(
            prims, b, fc="gold" if reflective else "0.55", ec="0.3", lw=0.5, alpha=0.8,
            label=once("reflector (laser landmark)" if reflective else "wall, obstacle")))
    for m in world.landmarks:
        ax.plot(*m["p_W"][:2], "s", color=m["rgba"][:3], ms=7, mec="k",
                label=once("camera landmark (its colour)"), ls="none")
    if zones:
        for z in world.magnetic_zones:
            ax.add_patch(Circle(z["p_W"][:2], z["radius"], fc="none", ec="purple", ls="--",
                                label=once("magnetic disturbance (compass deflected)")))


def run_fig11(out: str | Path, *, scenario_file=None, overrides=()) -> dict:
    """Fig. 11 into ``out``: fig11.png, log.csv, summary.json."""
    out = Path(out)
    scenario = load_scenario(filename=scenario_file, scenario_name="fig11",
                             scenario_text=list(overrides))
    run = run_localization(scenario, label="fig11")
    period = 1.0 / scenario.sensors.encoders.rate_hz
    world = load_world(resolve_world_path(scenario.world))
    configs, columns = {}, {"t": run["t"], "x": run["truth"][:, 0], "y": run["truth"][:, 1],
                            "theta": run["truth"][:, 2]}
    for name, est in run["estimates"].items():
        state = run["states"][name]
        configs[name] = {
            **estimate_errors(run["t"], run["truth"], est, period),
            "corrections": {sensor: c._asdict() for sensor, c in state.counts.items()
                            if sensor != "map_match" or scenario.localization.map is not None},
            "odometry_invalid": state.odometry_invalid,
            "mean_nis": {sensor: (state.nis_sum[sensor] / c.accepted if c.accepted else None)
                         for sensor, c in state.counts.items()},
        }
        key = name.replace("+", "_")
        columns.update({f"{key}_x": est[:, 0], f"{key}_y": est[:, 1], f"{key}_theta": est[:, 2]})
    write_csv(out / "log.csv", columns)

    fig, ax = plt.subplots(figsize=(10, 8))
    draw_world_top(ax, world)
    ax.plot(run["truth"][:, 0], run["truth"][:, 1], "k-", lw=2.5, label="ground truth")
    styles = ["--", "-.", ":", "-"]
    for (name, est), style in zip(run["estimates"].items(), styles):
        ax.plot(est[:, 0], est[:, 1], style, lw=1.5,
                label=f"{name} (RMSE {100 * configs[name]['rmse_position_m']:.1f} cm)")
    ax.set_aspect("equal")
    lo, hi = world.xy_bounds(0.3)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_xlabel("X [m]")
    ax.set_ylabel("Y [m]")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title("Fig. 11: the estimated trajectory of each EKF configuration")
    figures = [save_figure(fig, out / "fig11.png")]

    fig, ax = plt.subplots(figsize=(9, 4))
    for name, est in run["estimates"].items():
        tv, position, _ = errors_against_truth(run["t"], run["truth"], est, period)
        ax.semilogy(tv, np.maximum(position, 1e-4), label=name)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("position error [m]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    figures.append(save_figure(fig, out / "fig11_errors.png"))

    odometry, fused = configs["odometry"], configs[DRIVING]
    warnings = [f"{name}: no {sensor} correction was accepted (does the world have them in view?)"
                for name, c in configs.items() for sensor, k in c["corrections"].items()
                if CONFIGURATIONS[name].get({"compass": "use_compass",
                                             "laser_landmarks": "use_laser_landmarks",
                                             "camera": "use_camera"}.get(sensor), False)
                and k["accepted"] == 0]
    summary = {
        "experiment": "fig11",
        "world": str(scenario.world),
        "reached_goal": run["reached_goal"],
        "simulated_time_s": run["end_time"],
        "configs": configs,
        "fusion_improvement_factor": odometry["rmse_position_m"] / fused["rmse_position_m"],
        # What the full fusion learned of the wheels and the laser (the laser's estimate
        # also takes in the landmark detector's own mean error, about −2 mm).
        "systematic_errors": systematic_errors(scenario, run["states"][DRIVING]),
        "warnings": warnings,
        "figures": [p.name for p in figures],
        "diagram": "diagram.svg",
    }
    write_text_atomic(out / "diagram.svg", run["diagram_svg"])
    write_json(out / "summary.json", summary)
    return summary
