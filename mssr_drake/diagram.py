"""The closed loop: a station and the navigation diagram, wired by name (docs/architecture.md).

- :func:`MakeStation` builds the station of a scenario: the simulated robot
  (:func:`~mssr_drake.systems.station.builder.MakeSimulatedStation`) or, with
  ``hardware=True``, the robot's serial devices
  (:func:`~mssr_drake.hw.station.MakeHardwareStation`), behind the same port names.
- :func:`ConnectToStation` wires the navigation diagram
  (:func:`~mssr_drake.systems.navigation.builder.MakeNavigation`) to either by port name.
- :func:`AddClosedLoop` is the one builder of the whole loop — the simulations,
  ``mssr hw run``, the hardware-in-the-loop tests and the benchmarks all use it — with
  a goal source where the navigation takes one, and loggers; :func:`build_closed_loop`
  builds it alone into a Diagram, and :func:`make_simulator` makes that diagram's
  Simulator, seeded from the scenario, with the one monitor that ends a run.
"""

import dataclasses as dc
import math

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder, EventStatus
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from mssr_drake.compiled import warm_up as warm_up_compiled
from mssr_drake.live_view import AddLiveView, live_meshcat_instance
from mssr_drake.messages import (
    FAILED,
    LOST,
    REACHED,
    STATUS_NAMES,
    TRACKING,
    WAITING,
    ControllerStatus,
    PlannerStatus,
)
from mssr_drake.progress import ProgressBar, progress_shown, raise_if_stop_requested, stop_watched
from mssr_drake.scenario import Scenario
from mssr_drake.systems.navigation.builder import MakeNavigation
from mssr_drake.systems.station.builder import MakeSimulatedStation, station_plant

#: The signals a closed loop logs (where its diagram has them), and their CSV column names.
LOGGED_SIGNALS = {
    "ground_truth.pose": ("x", "y", "theta"),
    "twist_command": ("v", "omega"),
    "base.wheel_speed_measured": ("omega_R", "omega_L"),
    "base.pose_measured": ("x_measured", "y_measured", "theta_measured"),
    "controller_status": ControllerStatus._fields,
}


def MakeStation(scenario: Scenario, *, hardware: bool = False, recorder=None,
                replay=None) -> Diagram:
    """The station Diagram of ``scenario``: the simulated robot, or with ``hardware`` its
    serial devices (``recorder`` and ``replay`` go to
    :func:`~mssr_drake.hw.station.MakeHardwareStation`). Their exported ports have the same
    names, except that only the simulation has ``ground_truth.pose`` and only the hardware
    a ``<device>.age`` per device."""
    if hardware:
        from mssr_drake.hw.station import MakeHardwareStation

        return MakeHardwareStation(scenario, recorder=recorder, replay=replay)
    return MakeSimulatedStation(scenario)


def ConnectToStation(builder: DiagramBuilder, station: Diagram, navigation: Diagram) -> list[str]:
    """Connects every navigation port to the station port of the same name.

    Returns the connected names. A navigation input that no station output
    feeds is left for the caller (e.g. ``goal_pose``).
    """
    connected = []
    for i in range(navigation.num_input_ports()):
        name = navigation.get_input_port(i).get_name()
        if station.HasOutputPort(name):
            builder.Connect(station.GetOutputPort(name), navigation.get_input_port(i))
            connected.append(name)
    for i in range(navigation.num_output_ports()):
        name = navigation.get_output_port(i).get_name()
        if station.HasInputPort(name):
            builder.Connect(navigation.get_output_port(i), station.GetInputPort(name))
            connected.append(name)
    return connected


@dc.dataclass
class ClosedLoop:
    """The built diagram and handles to its parts: the ``station`` and ``navigation`` halves
    (subsystems of ``diagram``), the ``loggers`` :func:`AddClosedLoop` added (a VectorLogSink
    by the name of the signal it logs, as ``loggers["ground_truth.pose"]``; none for a loop
    built without them), and whether the station is the ``hardware`` one."""

    diagram: Diagram
    station: Diagram
    navigation: Diagram
    loggers: dict = dc.field(default_factory=dict)
    hardware: bool = False
    #: The navigation run's time limit, once :func:`make_simulator` set it (RouteClock).
    route_clock: object = None


def AddClosedLoop(builder: DiagramBuilder, scenario: Scenario, *, hardware: bool = False,
                  recorder=None, replay=None, goal: np.ndarray | None = None, extra_ekfs=None,
                  extra_logs=()) -> tuple[Diagram, Diagram, dict]:
    """Adds to ``builder`` the station (simulated, or with ``hardware`` the serial devices),
    the navigation diagram wired to it by name, a constant goal (where the navigation takes
    one: ``goal``, default the scenario's) and loggers; exports ``controller_status`` and,
    navigating, ``planner_status``. Returns (station, navigation, loggers by port name).

    The loggers (every ``scenario.log_period``) are those of :data:`LOGGED_SIGNALS` that the
    loop has, and ``extra_logs``: more navigation or station output ports by name.
    """
    station = builder.AddNamedSystem("station", MakeStation(
        scenario, hardware=hardware, recorder=recorder, replay=replay))
    navigation = builder.AddNamedSystem("navigation", MakeNavigation(scenario,
                                                                     extra_ekfs=extra_ekfs))
    ConnectToStation(builder, station, navigation)
    if navigation.HasInputPort("goal_pose"):
        goal = np.asarray(scenario.goal_pose.to_vector() if goal is None else goal, dtype=float)
        goal_source = builder.AddNamedSystem("goal", ConstantVectorSource(goal))
        builder.Connect(goal_source.get_output_port(), navigation.GetInputPort("goal_pose"))
    builder.ExportOutput(navigation.GetOutputPort("controller_status"), "controller_status")
    for name in ("planner_status", "localization_status"):
        if navigation.HasOutputPort(name):
            builder.ExportOutput(navigation.GetOutputPort(name), name)
    meshcat = live_meshcat_instance()
    if meshcat is not None:         # inside mssr_drake.live_view.live_meshcat(): watch it run
        world = None
        if scenario.world is not None:
            from mssr_drake.world import load_world, resolve_world_path

            world = load_world(resolve_world_path(scenario.world))
        AddLiveView(builder, meshcat, station=station, navigation=navigation, world=world,
                    people=scenario.people)
    loggers = {}
    for name in list(LOGGED_SIGNALS) + list(extra_logs):
        system = station if station.HasOutputPort(name) else navigation
        if not system.HasOutputPort(name) or name in loggers:
            continue  # e.g. base.pose_measured when the EKF feeds the controller
        loggers[name] = LogVectorOutput(system.GetOutputPort(name), builder, scenario.log_period)
        loggers[name].set_name(f"log {name}")      # (its box in diagram.svg says what it logs)
    return station, navigation, loggers


def MakeClosedLoop(scenario: Scenario, *, hardware: bool = False, recorder=None, replay=None,
                   goal: np.ndarray | None = None, extra_ekfs=None,
                   extra_logs=()) -> ClosedLoop:
    """The whole loop of :func:`AddClosedLoop` as one Diagram, with handles to its parts (named
    as the other builders are: ``MakeStation``, ``MakeNavigation``)."""
    builder = DiagramBuilder()
    station, navigation, loggers = AddClosedLoop(
        builder, scenario, hardware=hardware, recorder=recorder, replay=replay, goal=goal,
        extra_ekfs=extra_ekfs, extra_logs=extra_logs)
    diagram = builder.Build()
    diagram.set_name("mssr_closed_loop")
    return ClosedLoop(diagram=diagram, station=station, navigation=navigation, loggers=loggers,
                      hardware=hardware)


#: The name :func:`MakeClosedLoop` had, kept for a release.
build_closed_loop = MakeClosedLoop


#: The termination's message when the frames at the start do not fit the known map.
MAP_MISMATCH = "the laser's frames at the start do not fit the map"


class RouteClock:
    """A navigation run's time limit from its route (``navigation.time_limit: route``).

    Each new plan, made at ``t`` with length ``L``, gives the run until
    ``t + route_time_factor · L / robot.max_linear_speed + route_time_slack``; a replan
    moves the limit only later (it needs more than is left), never earlier. Before the
    first plan the run has the start's sweep (``scanner.sweep_start_time`` +
    ``sweep_duration``, unless the scanner is fixed) plus the slack. ``deadline`` is the limit now;
    ``expired`` says whether the run ended by it."""

    def __init__(self, scenario: Scenario):
        nav, scanner = scenario.navigation, scenario.scanner
        self.speed = scenario.robot.max_linear_speed
        self.factor, self.slack = nav.route_time_factor, nav.route_time_slack
        sweep_end = scanner.sweep_start_time + (scanner.sweep_duration
                                                if scanner.mode != "fixed" else 0.0)
        self.deadline = sweep_end + self.slack
        self.plan = (None, None)             # (replans, length) of the plan seen last
        self.expired = False
        self.last_t = None

    def update(self, t: float, replans: float, length: float, localizing: bool = False) -> bool:
        """Takes the planner's status at ``t``; True once the route's time is up. The time the
        localizer spends without a pose (``localizing``: finding itself, at the start or after
        a loss) is the robot's, not the route's: the limit moves on by it."""
        if localizing and self.last_t is not None:
            self.deadline += t - self.last_t
        self.last_t = t
        if math.isfinite(length) and length > 0 and (replans, length) != self.plan:
            self.plan = (replans, length)
            self.deadline = max(self.deadline,
                                t + self.factor * length / self.speed + self.slack)
        self.expired = t > self.deadline
        return self.expired

    @property
    def message(self) -> str:
        return f"out of time for the route ({self.deadline:.0f} s)"


def termination_monitor(diagram: Diagram, scenario: Scenario, route_clock=None):
    """The one rule that ends a run early, as a Simulator monitor: navigating, when the
    planner finds no path, reaches the goal (with ``stop_at_goal``), or the route's time
    is up (``route_clock``, a :class:`RouteClock`); otherwise, with ``stop_at_goal``, when
    the controller reports the goal reached. None if nothing ends it early."""
    # (the monitor runs after every step: one entry read by its field's index)
    if diagram.HasOutputPort("planner_status"):
        planner_port = diagram.GetOutputPort("planner_status")
        code_index = PlannerStatus._fields.index("code")
        replans_index = PlannerStatus._fields.index("replans")
        length_index = PlannerStatus._fields.index("path_length")
        localization_port = (diagram.GetOutputPort("localization_status")
                             if diagram.HasOutputPort("localization_status") else None)
        told = scenario.localization.mode == "tracking"

        def monitor(root_context):
            status = planner_port.Eval(root_context)
            code = int(status[code_index])
            if code == FAILED or (code == REACHED and scenario.stop_at_goal):
                return EventStatus.ReachedTermination(diagram, STATUS_NAMES[code])
            localizing = False
            if localization_port is not None:
                state = int(localization_port.Eval(root_context)[0])
                localizing = state != TRACKING
                if told and state == LOST and code == WAITING:
                    # Told where it starts, the frames there do not fit the map: the map's
                    # frame is not the world's (or the start is wrong). Not driven on.
                    return EventStatus.ReachedTermination(diagram, MAP_MISMATCH)
            if route_clock is not None and code != REACHED and route_clock.update(
                    root_context.get_time(), status[replans_index], status[length_index],
                    localizing):
                return EventStatus.ReachedTermination(diagram, route_clock.message)
            return EventStatus.DidNothing()

        return monitor
    if scenario.stop_at_goal:
        status_port = diagram.GetOutputPort("controller_status")
        at_goal_index = ControllerStatus._fields.index("at_goal")

        def monitor(root_context):
            if status_port.Eval(root_context)[at_goal_index] > 0.5:
                return EventStatus.ReachedTermination(diagram, "goal reached")
            return EventStatus.DidNothing()

        return monitor
    return None


def make_simulator(scenario: Scenario, loop: ClosedLoop, initial_pose: np.ndarray | None = None,
                   *, realtime: bool = False) -> Simulator:
    """A Simulator for ``loop`` with the scenario's simulator configuration, its random
    context seeded from ``scenario.random_seed``, the simulated robot put at
    ``initial_pose`` (default the scenario's), and :func:`termination_monitor`. With
    ``realtime``, or inside :func:`mssr_drake.live_view.live_meshcat`, it keeps pace with
    the wall clock (a real robot's, or a person's watching)."""
    simulator = Simulator(loop.diagram)
    ApplySimulatorConfig(scenario.simulator_config, simulator)
    if realtime or live_meshcat_instance() is not None:   # a live view is paced to be watched
        simulator.set_target_realtime_rate(1.0)
    context = simulator.get_mutable_context()
    # SetRandomContext resets state to its declared defaults (docs/architecture.md, conventions),
    # so the initial pose is set after it.
    loop.diagram.SetRandomContext(context, RandomGenerator(scenario.random_seed))
    if not loop.hardware:
        plant = station_plant(loop.station)
        pose0 = np.asarray(scenario.initial_pose.to_vector() if initial_pose is None
                           else initial_pose)
        plant.set_pose(plant.GetMyMutableContextFromRoot(context), pose0)
    if loop.diagram.HasOutputPort("planner_status") and scenario.navigation.time_limit == "route":
        loop.route_clock = RouteClock(scenario)
    monitor = termination_monitor(loop.diagram, scenario, loop.route_clock)
    if monitor is not None:
        simulator.set_monitor(monitor)
    # (the compiled kernels loaded with the simulator, not at their first call in the loop: in
    # the arch corridor's 3 s run that was 0.7–0.9 s, the first of them loading Numba itself)
    warm_up_compiled()
    simulator.Initialize()
    return simulator


def advance(simulator: Simulator, duration: float, *, label: str, note=None,
            unit: str = "s simulated", limit=None) -> None:
    """``simulator.AdvanceTo(duration)``, with a progress bar of the simulated time
    against ``duration`` on stderr when progress is shown
    (:func:`mssr_drake.progress.show_progress`). The bar rides on the simulator's
    monitor after the one already set, so the steps, and the results, are those of a
    plain ``AdvanceTo``. ``note``, a function of the root context, adds a few words to
    the bar (a hardware run's device ages); ``unit`` names the time (a hardware run's is
    real time). ``limit``, a function, gives the time the run has now (a
    :class:`RouteClock`'s deadline): the bar's whole way follows it, up to ``duration``."""
    shown = progress_shown()
    if not (shown or stop_watched()):
        simulator.AdvanceTo(duration)
        return
    context = simulator.get_context()
    bar = None                             # (a run watched for stops only draws nothing)
    if shown:
        bar = ProgressBar(duration, label=label, unit=unit, integer=False,
                          note_fn=None if note is None else lambda: note(context))
    inner = simulator.get_monitor()

    def monitor(root_context):
        raise_if_stop_requested()          # a Ctrl-C that a callback swallowed
        if bar is not None:
            if limit is not None:
                bar.set_total(min(duration, limit()))
            bar.update(root_context.get_time())
        return inner(root_context) if inner is not None else EventStatus.DidNothing()

    simulator.set_monitor(monitor)
    ending = "interrupted"
    try:
        status = simulator.AdvanceTo(duration)
        ending = (f"ended early: {status.message()}" if status.reason()
                  == status.ReturnReason.kReachedTerminationCondition else "")
    finally:
        if inner is not None:
            simulator.set_monitor(inner)
        else:
            simulator.clear_monitor()
        if bar is not None:
            bar.update(simulator.get_context().get_time())
            bar.close(ending)

