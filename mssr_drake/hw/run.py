"""``mssr hw run`` and ``mssr hw replay``: the navigation diagram on the real robot, and
a recorded run played back through the same diagram."""

from pathlib import Path

from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, EventStatus
from pydrake.systems.primitives import LogVectorOutput

from mssr_drake.navigation import ConnectToStation, MakeNavigation
from mssr_drake.results import write_csv, write_json
from mssr_drake.scenario import Scenario
from mssr_drake.station import MakeStation
from mssr_drake.systems.planner import FAILED, REACHED, STATUS_NAMES


def add_hardware_loop(builder, scenario: Scenario, *, recorder=None, replay=None):
    """The hardware station and the navigation diagram of ``scenario``, wired by port
    name into ``builder``; returns (station, navigation)."""
    station = builder.AddNamedSystem("station", MakeStation(
        scenario, hardware=True, recorder=recorder, replay=replay))
    navigation = builder.AddNamedSystem("navigation", MakeNavigation(scenario))
    ConnectToStation(builder, station, navigation)
    return station, navigation


def run_hardware(scenario: Scenario, out, *, record=None, replay=None,
                 realtime: bool = True) -> dict:
    """Runs ``scenario``'s navigation on the hardware station (or on ``replay``'s records)
    until the goal, no path, or ``simulation_duration``; every way out sends the base a
    zero command. Writes log.csv and summary.json into ``out``."""
    from mssr_drake.hw.record import SCENARIO, SCENARIO_DEVICE, Recorder
    from mssr_drake.hw.station import stop
    from mssr_drake.analysis.montecarlo import scenario_to_text

    out = Path(out)
    recorder = None
    if record is not None:
        recorder = Recorder(record)
        recorder.record(SCENARIO_DEVICE, SCENARIO, scenario_to_text(scenario).encode())
    builder = DiagramBuilder()
    station, navigation = add_hardware_loop(builder, scenario, recorder=recorder, replay=replay)
    period = scenario.log_period
    if navigation.HasOutputPort("pose_estimate"):
        estimate_port = navigation.GetOutputPort("pose_estimate")
    else:
        estimate_port = station.GetOutputPort("base.pose_measured")
    loggers = {"estimate": LogVectorOutput(estimate_port, builder, period),
               "twist": LogVectorOutput(navigation.GetOutputPort("twist_command"), builder,
                                        period)}
    diagram = builder.Build()
    simulator = Simulator(diagram)
    if realtime:
        simulator.set_target_realtime_rate(1.0)
    status_port = navigation.GetOutputPort("planner_status") \
        if navigation.HasOutputPort("planner_status") else None

    def monitor(context):
        if status_port is not None:
            code = int(status_port.Eval(navigation.GetMyContextFromRoot(context))[0])
            if code in (REACHED, FAILED):
                return EventStatus.ReachedTermination(diagram, STATUS_NAMES[code])
        return EventStatus.DidNothing()

    simulator.set_monitor(monitor)
    ended = "the run's duration"
    import signal
    import threading

    def terminate(signum, frame):
        raise KeyboardInterrupt

    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, terminate)   # SIGTERM stops as Ctrl-C does
    try:
        simulator.AdvanceTo(scenario.simulation_duration)
    except KeyboardInterrupt:
        ended = "interrupted"
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
        if replay is None:
            stop(station)              # an exception, Ctrl-C or the end: the base stops
        if recorder is not None:
            recorder.close()
    context = simulator.get_context()
    logs = {k: v.FindLog(context) for k, v in loggers.items()}
    t = logs["estimate"].sample_times()
    est, twist = logs["estimate"].data().T, logs["twist"].data().T
    code = int(status_port.Eval(navigation.GetMyContextFromRoot(context))[0]) \
        if status_port is not None else -1
    summary = {"command": "hw replay" if replay is not None else "hw run",
               "reached_goal": code == REACHED,
               "planner": STATUS_NAMES.get(code, "none"),
               "ended": STATUS_NAMES[code] if code in (REACHED, FAILED) else ended,
               "time_s": float(context.get_time()),
               "final_estimate": [float(v) for v in est[-1]] if len(est) else None,
               "recording": str(record) if record is not None else None}
    out.mkdir(parents=True, exist_ok=True)
    if len(t):
        write_csv(out / "log.csv", {"t": t, "x": est[:, 0], "y": est[:, 1], "theta": est[:, 2],
                                    "v": twist[:, 0], "omega": twist[:, 1]})
    write_json(out / "summary.json", summary)
    summary["estimates"] = est          # (not in the file: for the caller)
    return summary


def replay_recording(path, out) -> dict:
    """Plays ``path`` back through the diagram of the scenario it was recorded with."""
    from mssr_drake.analysis.montecarlo import scenario_from_text
    from mssr_drake.hw.record import read_recording, recorded_scenario

    records = read_recording(path)
    scenario = scenario_from_text(recorded_scenario(records))
    return run_hardware(scenario, out, replay=records, realtime=False)


__all__ = ["add_hardware_loop", "run_hardware", "replay_recording"]
