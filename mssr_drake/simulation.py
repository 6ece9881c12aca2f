"""Closed-loop simulation: the station and the navigation diagram, wired by name.

``simulate_pose_control(scenario)`` runs one pose-control run (the fig. 12
experiment is three of them) and returns its logged signals; the metrics of a
run are pure functions of those (:mod:`mssr_drake.analysis.metrics`).
"""

import dataclasses as dc

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder, EventStatus
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from mssr_drake.navigation import ConnectToStation, MakeNavigation
from mssr_drake.scenario import Scenario
from mssr_drake.station import MakeStation, station_plant

#: The signals a pose-control run logs, and their CSV column names.
LOGGED_SIGNALS = {
    "ground_truth.pose": ("x", "y", "theta"),
    "twist_command": ("v", "omega"),
    "base.wheel_speed_measured": ("omega_R", "omega_L"),
    "base.pose_measured": ("x_measured", "y_measured", "theta_measured"),
    "controller_status": ("at_goal", "invalid_input", "time_goal_reached", "aligning"),
}


@dc.dataclass
class ClosedLoop:
    """The built diagram and handles to its parts."""

    diagram: Diagram
    station: Diagram
    navigation: Diagram
    loggers: dict


def build_closed_loop(scenario: Scenario, *, goal: np.ndarray | None = None,
                      extra_ekfs=None, extra_logs=()) -> ClosedLoop:
    """Station + navigation + a constant goal (or the waypoints) + loggers, as one Diagram.

    ``extra_logs`` names more navigation or station output ports to log.
    """
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", MakeStation(scenario))
    navigation = builder.AddNamedSystem("navigation", MakeNavigation(scenario,
                                                                     extra_ekfs=extra_ekfs))
    ConnectToStation(builder, station, navigation)
    if navigation.HasInputPort("goal_pose"):
        goal = np.asarray(scenario.goal_pose.to_vector() if goal is None else goal, dtype=float)
        goal_source = builder.AddNamedSystem("goal", ConstantVectorSource(goal))
        builder.Connect(goal_source.get_output_port(), navigation.GetInputPort("goal_pose"))
    builder.ExportOutput(navigation.GetOutputPort("controller_status"), "controller_status")
    if navigation.HasOutputPort("planner_status"):
        builder.ExportOutput(navigation.GetOutputPort("planner_status"), "planner_status")
    loggers = {}
    for name in list(LOGGED_SIGNALS) + list(extra_logs):
        system = station if station.HasOutputPort(name) else navigation
        if not system.HasOutputPort(name):
            continue  # e.g. base.pose_measured when the EKF feeds the controller
        loggers[name] = LogVectorOutput(system.GetOutputPort(name), builder, scenario.log_period)
    diagram = builder.Build()
    diagram.set_name("mssr_pose_control")
    return ClosedLoop(diagram=diagram, station=station, navigation=navigation, loggers=loggers)


def make_simulator(scenario: Scenario, loop: ClosedLoop,
                   initial_pose: np.ndarray | None = None) -> Simulator:
    """A Simulator for ``loop``, its random context seeded from ``scenario.random_seed``."""
    simulator = Simulator(loop.diagram)
    ApplySimulatorConfig(scenario.simulator_config, simulator)
    context = simulator.get_mutable_context()
    # SetRandomContext resets state to its declared defaults (DESIGN.md §5),
    # so the initial pose is set after it.
    loop.diagram.SetRandomContext(context, RandomGenerator(scenario.random_seed))
    plant = station_plant(loop.station)
    pose0 = np.asarray(scenario.initial_pose.to_vector() if initial_pose is None else initial_pose)
    plant.set_pose(plant.GetMyMutableContextFromRoot(context), pose0)
    if loop.diagram.HasOutputPort("planner_status"):
        # Navigating: the run ends at the goal (if stop_at_goal) or when no path is left.
        from mssr_drake.systems.planner import FAILED, REACHED

        planner_port = loop.diagram.GetOutputPort("planner_status")

        def monitor(root_context):
            code = int(planner_port.Eval(root_context)[0])
            if code == FAILED:
                return EventStatus.ReachedTermination(loop.diagram, "no path to the goal")
            if code == REACHED and scenario.stop_at_goal:
                return EventStatus.ReachedTermination(loop.diagram, "goal reached")
            return EventStatus.DidNothing()

        simulator.set_monitor(monitor)
    elif scenario.stop_at_goal:
        status_port = loop.diagram.GetOutputPort("controller_status")

        def monitor(root_context):
            if status_port.Eval(root_context)[0] > 0.5:
                return EventStatus.ReachedTermination(loop.diagram, "goal reached")
            return EventStatus.DidNothing()

        simulator.set_monitor(monitor)
    simulator.Initialize()
    return simulator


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

    def __getitem__(self, name):
        return self.columns[name]

    def pose(self) -> np.ndarray:
        return np.stack([self.columns["x"], self.columns["y"], self.columns["theta"]], axis=-1)


def simulate_pose_control(scenario: Scenario, *, goal=None, initial_pose=None) -> RunLog:
    """Runs the closed loop until the goal is reached or the duration ends."""
    loop = build_closed_loop(scenario, goal=goal)
    simulator = make_simulator(scenario, loop, initial_pose)
    simulator.AdvanceTo(scenario.simulation_duration)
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
    status = loop.diagram.GetOutputPort("controller_status").Eval(context)
    time_to_goal = float(status[2]) if status[0] > 0.5 and np.isfinite(status[2]) else None
    return RunLog(t=t.copy(), columns=columns, end_time=end_time, time_to_goal=time_to_goal)
