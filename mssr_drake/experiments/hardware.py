"""``mssr hw run`` and ``mssr hw replay``: the navigation diagram on the real robot, and
a recorded run played back through the same diagram.

Both build the closed loop with :func:`mssr_drake.diagram.build_closed_loop` (the
simulations' own builder) on the hardware station, and end it by the same rule
(:func:`mssr_drake.diagram.termination_monitor`).
"""

import contextlib
import math
import signal
import threading
from pathlib import Path

import numpy as np

from mssr_drake.diagram import advance, build_closed_loop, make_simulator
from mssr_drake.messages import (
    FAILED,
    LOCALIZATION_NAMES,
    REACHED,
    STATUS_NAMES,
    LocalizationStatus,
    PlannerStatus,
)
from mssr_drake.realtime import RealTimeLoop
from mssr_drake.results import write_csv, write_json, write_text_atomic
from mssr_drake.scenario import Scenario, scenario_from_text, scenario_to_text

#: What a hardware run logs beside the closed loop's own signals.
HARDWARE_LOGS = ("pose_estimate", "localization_status")


def run_hardware(scenario: Scenario, out, *, record=None, replay=None,
                 realtime: bool = True, bag: bool = False, priority: bool = False) -> dict:
    """Runs ``scenario``'s navigation on the hardware station (or on ``replay``'s records)
    until the goal, no path, or ``simulation_duration``; every way out sends the base a
    zero command. Writes log.csv, trajectory.png, diagram.svg and summary.json into ``out``
    (``bag``: the run as a rosbag2 bag too, ``out``/run/; docs/rosbag.md). A live run keeps
    its period by :class:`~mssr_drake.realtime.RealTimeLoop` (``priority``: at a real-time
    priority, where the user may have one; summary.json's ``scheduling`` says what it got)."""
    from mssr_drake.experiments.bag import MakeBaggedLoop, bag_record, write_bag_folder
    from mssr_drake.hw.record import SCENARIO, SCENARIO_DEVICE, Recorder
    from mssr_drake.hw.station import device_counters, stop

    out = Path(out)
    if bag:
        from mssr_drake.rosbag import require_rosbags

        require_rosbags()               # (before a device is opened)
    recorder = None
    if record is not None:
        recorder = Recorder(record)
        recorder.record(SCENARIO_DEVICE, SCENARIO, scenario_to_text(scenario).encode())
    kwargs = dict(hardware=True, recorder=recorder, replay=replay, extra_logs=HARDWARE_LOGS)
    loop, bag_loggers = (MakeBaggedLoop(scenario, **kwargs) if bag else
                         (build_closed_loop(scenario, **kwargs), None))
    live = realtime and replay is None
    simulator = make_simulator(scenario, loop, realtime=live)
    ended = "the run's duration"
    pacing = RealTimeLoop(priority=priority) if live else contextlib.nullcontext()

    def terminate(signum, frame):
        raise KeyboardInterrupt

    previous = None
    stopped = None
    if threading.current_thread() is threading.main_thread() \
            and signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
        # SIGTERM stops as Ctrl-C does (the command line has its own handler: kept)
        previous = signal.signal(signal.SIGTERM, terminate)
    clock = loop.route_clock             # (the bar's whole way: the route's time, not 1800 s)
    try:
        with pacing:
            simulator.ResetStatistics()      # (the real-time schedule starts here)
            advance(simulator, scenario.simulation_duration,
                    label="hw replay" if replay is not None else "hw run",
                    unit="s replayed" if replay is not None else "s of real time",
                    note=_device_ages(loop.station),
                    limit=None if clock is None else (lambda: clock.deadline))
    except KeyboardInterrupt as e:
        ended = "interrupted"
        stopped = e
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
        if replay is None:
            stop(loop.station)         # an exception, Ctrl-C or the end: the base stops
        if recorder is not None:
            recorder.close()
    context = simulator.get_context()
    estimate = "pose_estimate" if "pose_estimate" in loop.loggers else "base.pose_measured"
    logs = {"estimate": loop.loggers[estimate].FindLog(context),
            "twist": loop.loggers["twist_command"].FindLog(context)}
    t = logs["estimate"].sample_times()
    est, twist = logs["estimate"].data().T, logs["twist"].data().T
    code = -1
    if loop.diagram.HasOutputPort("planner_status"):
        code = int(PlannerStatus(*loop.diagram.GetOutputPort("planner_status").Eval(context)).code)
    summary = {"command": "hw replay" if replay is not None else "hw run",
               "reached_goal": code == REACHED,
               "planner": STATUS_NAMES.get(code, "none"),
               "ended": STATUS_NAMES[code] if code in (REACHED, FAILED) else ended,
               "time_s": float(context.get_time()),
               "final_estimate": [float(v) for v in est[-1]] if len(est) else None,
               "recording": str(record) if record is not None else None,
               "scheduling": pacing.got if live else "not in real time",
               "devices": device_counters(loop.station)}
    out.mkdir(parents=True, exist_ok=True)
    columns = {"t": t, "x": est[:, 0], "y": est[:, 1], "theta": est[:, 2],
               "v": twist[:, 0], "omega": twist[:, 1]}
    if "localization_status" in loop.loggers:
        # on the building's map: the localizer's state (0 tracking, 1 global, 2 ambiguous,
        # 3 lost) and its match score, and the summary's time in each state
        status = LocalizationStatus(*loop.loggers["localization_status"].FindLog(context)
                                    .data())
        columns.update({"localization_state": status.state, "match_score": status.score})
        dt = np.diff(t, append=t[-1]) if len(t) else np.zeros(0)
        summary["localization"] = {
            "map": scenario.localization.map, "mode": scenario.localization.mode,
            "time_in_state_s": {name: float(dt[np.asarray(status.state) == code].sum())
                                for code, name in LOCALIZATION_NAMES.items()},
            "final_state": (LOCALIZATION_NAMES[int(status.state[-1])] if len(t) else None)}
    figures = []
    from mssr_drake.diagram_svg import diagram_svg

    write_text_atomic(out / "diagram.svg", diagram_svg(loop.diagram,
                                                 title=f"mssr {summary['command']}"))
    summary["diagram"] = "diagram.svg"
    if len(t):
        write_csv(out / "log.csv", columns)
        grid = (loop.navigation.GetOutputPort("navigation_map").Eval(
            loop.navigation.GetMyContextFromRoot(context))
            if loop.navigation.HasOutputPort("navigation_map") else None)
        figures.append(plot_hardware_run(out / "trajectory.png", scenario, est, grid,
                                         title=f"mssr {summary['command']}: "
                                               f"{summary['ended']}, {t[-1]:.1f} s"))
    summary["figures"] = [p.name for p in figures]
    if bag and len(t):
        summary["bag"] = write_bag_folder(bag_record(loop, context, bag_loggers), out,
                                          scenario)
    write_json(out / "summary.json", summary)
    if stopped is not None and replay is not None:
        # a replay stopped half-way is not the recording's run: its files are written, and
        # the stop goes on (the command's exit 130 or 143, the folder marked unfinished)
        raise stopped
    summary["estimates"] = est          # (not in the file: for the caller)
    return summary


def plot_hardware_run(path: Path, scenario: Scenario, estimate, grid=None, *, title: str):
    """trajectory.png of a hardware run: the map the robot made (if it made one), the path it
    estimated it drove, its start and goal — in world metres."""
    from mssr_drake.plotting import draw_map, draw_pose, plt
    from mssr_drake.results import save_figure

    fig, ax = plt.subplots(figsize=(6.4, 6.0))
    if grid is not None:
        draw_map(ax, grid)
    est = np.asarray(estimate, float).reshape(-1, 3)
    if len(est):
        ax.plot(est[:, 0], est[:, 1], "b-", lw=1.8, label="driven (the robot's estimate)")
    draw_pose(ax, *scenario.initial_pose.to_vector(), color="k", label="start")
    draw_pose(ax, *scenario.goal_pose.to_vector(), color="m", label="goal")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("X [m]")
    ax.set_ylabel("Y [m]")
    ax.set_title(title, fontsize=9)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=3, fontsize=7,
              frameon=False)
    return save_figure(fig, path)


def _device_ages(station):
    """A note for the progress bar: how old each device's latest data is."""
    ports = [(port.get_name()[:-len(".age")], port) for port in
             (station.get_output_port(i) for i in range(station.num_output_ports()))
             if port.get_name().endswith(".age")]

    def note(root_context) -> str:
        context = station.GetMyContextFromRoot(root_context)
        ages = []
        for name, port in ports:
            age = float(port.Eval(context)[0])
            ages.append(f"{name} {age:.2f}" if math.isfinite(age) else f"{name} -")
        return "ages [s]: " + ", ".join(ages)

    return note


def replay_recording(path, out, *, bag: bool = False) -> dict:
    """Plays ``path`` back through the diagram of the scenario it was recorded with (``bag``:
    the replayed run as a rosbag2 bag too, ``out``/run/)."""
    from mssr_drake.hw.record import read_recording, recorded_scenario

    records = read_recording(path)
    scenario = scenario_from_text(recorded_scenario(records),
                                  where=f"{path}: the recorded scenario")
    return run_hardware(scenario, out, replay=records, realtime=False, bag=bag)


__all__ = ["run_hardware", "replay_recording"]
