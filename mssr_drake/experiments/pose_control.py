"""Pose control (§5–6): one run of the closed loop, as signals and as a result folder, and
the fig. 12 experiment.

``simulate_pose_control(scenario)`` runs the closed loop until the goal or the
duration and returns its logged signals (a :class:`RunLog`); the metrics of a run
are pure functions of those (:mod:`mssr_drake.analysis.metrics`).
``run_pose_control(scenario, out)`` writes ``log.csv`` and ``summary.json``;
``run_fig12(out)`` runs the paper's three goals and draws fig. 12.
"""

import dataclasses as dc
import math
from pathlib import Path

import numpy as np

from mssr_drake.analysis.metrics import (
    REACHED_HEADING_DEG,
    REACHED_POSITION_M,
    final_pose_error,
    largest_increase,
    lyapunov_along,
    lyapunov_tolerance,
)
from mssr_drake.diagram import LOGGED_SIGNALS, advance, build_closed_loop, make_simulator
from mssr_drake.diagram_svg import diagram_svg
from mssr_drake.messages import ControllerStatus
from mssr_drake.numeric import path_length
from mssr_drake.plotting import draw_pose, plt
from mssr_drake.results import save_figure, write_csv, write_json, write_text_atomic
from mssr_drake.scenario import Scenario, ScenarioError, load_scenario
from mssr_drake.systems.navigation.lyapunov_math import navigation_variables

#: §6, fig. 12: from (0, 0, 0) to (2, 2, 30°), (2, 2, 60°) and (2, 2, 90°);
#: the scenarios of that name in models/mssr.scenarios.yaml.
FIG12_SCENARIOS = ("fig12_30", "fig12_60", "fig12_90")


@dc.dataclass
class RunLog:
    """The logged signals of one run, sampled every ``scenario.log_period``.

    The last row is the state at the end of the simulation (which a stop at
    the goal may put between two log periods).
    """

    t: np.ndarray
    columns: dict  # name -> (N,) array, the names of LOGGED_SIGNALS
    end_time: float = 0.0
    # The time of the controller update that first found the goal reached
    # (and it stayed reached until the end), or None.
    time_to_goal: float | None = None
    # The diagram that ran, drawn (diagram.svg), where the run was asked to draw it.
    diagram_svg: str | None = None

    def __getitem__(self, name):
        return self.columns[name]

    def pose(self) -> np.ndarray:
        return np.stack([self.columns["x"], self.columns["y"], self.columns["theta"]], axis=-1)


def simulate_pose_control(scenario: Scenario, *, goal=None, initial_pose=None,
                          label: str = "pose control", draw: bool = False) -> RunLog:
    """Runs the closed loop until the goal is reached or the duration ends (``label``
    names it on the progress bar; ``draw``: the log keeps the diagram drawn)."""
    loop = build_closed_loop(scenario, goal=goal)
    drawing = diagram_svg(loop.diagram, title=f"mssr {label}") if draw else None
    simulator = make_simulator(scenario, loop, initial_pose)
    advance(simulator, scenario.simulation_duration, label=label)
    context = simulator.get_context()
    end_time = context.get_time()
    first_log = loop.loggers["ground_truth.pose"].FindLog(context)
    if first_log.num_samples() == 0 or first_log.sample_times()[-1] < end_time:
        # Log the final state too: a stop at the goal falls between log samples.
        for logger in loop.loggers.values():
            logger.ForcedPublish(logger.GetMyContextFromRoot(context))
    columns = {}
    t = None
    for name, names in LOGGED_SIGNALS.items():
        if name not in loop.loggers:
            continue
        log = loop.loggers[name].FindLog(context)
        t = log.sample_times() if t is None else t
        data = log.data()
        for row, column in zip(data, names):
            columns[column] = row.copy()
    status = ControllerStatus(*loop.diagram.GetOutputPort("controller_status").Eval(context))
    time_to_goal = (float(status.time_goal_reached)
                    if status.at_goal > 0.5 and np.isfinite(status.time_goal_reached) else None)
    return RunLog(t=t.copy(), columns=columns, end_time=end_time, time_to_goal=time_to_goal,
                  diagram_svg=drawing)


def summarize_run(scenario: Scenario, log: RunLog, *, name: str) -> dict:
    """The figures of merit of one pose-control run."""
    goal = np.asarray(scenario.goal_pose.to_vector())
    pose = log.pose()
    position_error, heading_error = final_pose_error(pose, goal)
    V = lyapunov_along(pose, goal, h=scenario.controller.h)
    increase = largest_increase(V)
    return {
        "name": name,
        "start": [scenario.initial_pose.x, scenario.initial_pose.y,
                  scenario.initial_pose.theta_deg],
        "goal": [scenario.goal_pose.x, scenario.goal_pose.y, scenario.goal_pose.theta_deg],
        "final_position_error_m": position_error,
        "final_heading_error_deg": heading_error,
        # Within 1 cm and 1° (fig. 12's acceptance), or twice the controller's
        # tolerance where that is looser.
        "reached_goal": bool(
            position_error < max(REACHED_POSITION_M, 2 * scenario.controller.position_tolerance)
            and heading_error < max(REACHED_HEADING_DEG,
                                    2 * scenario.controller.heading_tolerance_deg)),
        "time_to_goal_s": log.time_to_goal,
        "simulated_time_s": float(log.end_time),
        "path_length_m": path_length(pose),
        "max_abs_v_mps": float(np.max(np.abs(log["v"]))),
        "max_abs_omega_radps": float(np.max(np.abs(log["omega"]))),
        "lyapunov_initial": float(V[0]),
        "lyapunov_final": float(V[-1]),
        "lyapunov_max_increase": increase,
        "lyapunov_nonincreasing": bool(increase <= lyapunov_tolerance(float(V[0]))),
        "invalid_input_samples": int(np.sum(log["invalid_input"] > 0.5)),
    }


def add_navigation_columns(scenario: Scenario, log: RunLog) -> None:
    """Adds (ρ, α, φ) of eq. 17 and V of eq. 20 along the true pose to ``log``."""
    goal = np.asarray(scenario.goal_pose.to_vector())
    pose = log.pose()
    rho, alpha, phi = navigation_variables(pose, np.broadcast_to(goal, pose.shape))
    log.columns.update(rho=rho, alpha=alpha, phi=phi,
                       V=lyapunov_along(pose, goal, h=scenario.controller.h))


def run_pose_control(scenario: Scenario, out: Path, *, name: str) -> tuple[dict, RunLog]:
    """Simulates one run into ``out``: log.csv, diagram.svg and summary.json.

    The returned log carries the derived columns of log.csv (ρ, α, φ, V) too.
    """
    log = simulate_pose_control(scenario, label=name, draw=True)
    summary = summarize_run(scenario, log, name=name)
    add_navigation_columns(scenario, log)
    write_csv(out / "log.csv", {"t": log.t, **log.columns})
    write_text_atomic(out / "diagram.svg", log.diagram_svg)
    write_json(out / "summary.json", summary)
    return summary, log


def plot_pose_runs(runs: list[tuple[dict, RunLog]], out: Path, *, title: str,
                   combined: str = "fig12.png") -> list[Path]:
    """Fig. 12: (a) the trajectories, (b) v(t), (c) ω(t), together (``combined``) and one by one."""
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    written = []

    def trajectories(ax):
        for k, (summary, log) in enumerate(runs):
            c = colors[k % len(colors)]
            label = (f"goal ({summary['goal'][0]:g}, {summary['goal'][1]:g}, "
                     f"{summary['goal'][2]:g}°)")
            ax.plot(log["x"], log["y"], color=c, label=label)
            gx, gy, gth = summary["goal"]
            draw_pose(ax, gx, gy, math.radians(gth), color=c)
        sx, sy, sth = runs[0][0]["start"]
        draw_pose(ax, sx, sy, math.radians(sth), color="k", label="start")
        ax.set_xlabel("X [m]")
        ax.set_ylabel("Y [m]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
        ax.set_title("a) trajectory")

    def signal(ax, key, ylabel, panel):
        for k, (summary, log) in enumerate(runs):
            ax.plot(log.t, log[key], color=colors[k % len(colors)],
                    label=f"θ₂ = {summary['goal'][2]:g}°")
        ax.set_xlabel("t [s]")
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
        ax.set_title(panel)

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.5))
    trajectories(axes[0])
    signal(axes[1], "v", "v [m/s]", "b) linear velocity")
    signal(axes[2], "omega", "ω [rad/s]", "c) angular velocity")
    fig.suptitle(title)
    written.append(save_figure(fig, out / combined))
    for filename, draw in [
        ("trajectories.png", trajectories),
        ("linear_velocity.png", lambda ax: signal(ax, "v", "v [m/s]", "linear velocity v(t)")),
        ("angular_velocity.png",
         lambda ax: signal(ax, "omega", "ω [rad/s]", "angular velocity ω(t)")),
    ]:
        fig, ax = plt.subplots(figsize=(6, 4.5))
        draw(ax)
        written.append(save_figure(fig, out / filename))
    fig, ax = plt.subplots(figsize=(6, 4.5))
    for k, (summary, log) in enumerate(runs):
        ax.semilogy(log.t, np.maximum(log.columns["V"], 1e-12), color=colors[k % len(colors)],
                    label=f"θ₂ = {summary['goal'][2]:g}°")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("V = ρ²/2 + (α² + hφ²)/2")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Lyapunov function along the runs")
    written.append(save_figure(fig, out / "lyapunov.png"))
    return written


def run_fig12(out: str | Path, *, scenario_file=None, overrides=()) -> dict:
    """The fig. 12 experiment into ``out``: runs/<name>/log.csv, PNGs, summary.json."""
    out = Path(out)
    for text in overrides:
        if any(key in str(text) for key in ("initial_pose", "goal_pose")):
            raise ScenarioError(
                f"override {text!r}: fig12 runs the paper's start and goals; change them "
                "with `mssr simulate --set ...` instead")
    runs = []
    for name in FIG12_SCENARIOS:
        scenario = load_scenario(filename=scenario_file, scenario_name=name,
                                 scenario_text=list(overrides))
        summary, log = run_pose_control(scenario, out / "runs" / name, name=name)
        runs.append((summary, log))
    figures = plot_pose_runs(runs, out, title="Fig. 12: Lyapunov pose control from (0, 0, 0)")
    write_text_atomic(out / "diagram.svg", runs[0][1].diagram_svg)   # (the three runs' is one)
    summary = {
        "experiment": "fig12",
        "diagram": "diagram.svg",
        "runs": [s for s, _ in runs],
        "all_reached_goal": all(s["reached_goal"] for s, _ in runs),
        "figures": [p.name for p in figures],
    }
    write_json(out / "summary.json", summary)
    return summary
