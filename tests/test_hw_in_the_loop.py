"""Hardware in the loop: the navigation diagram, unchanged, on the hardware station, against
the six emulators over pseudo-terminals driven by a simulated robot, in real time."""

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, EventStatus

from mssr_drake.hw.emulators.robot import EmulatedRobot
from mssr_drake.hw.station import stop
from mssr_drake.navigation import ConnectToStation, MakeNavigation
from mssr_drake.scenario import load_scenario
from mssr_drake.station import MakeStation
from mssr_drake.systems.planner import FAILED, REACHED


SCENARIO = [
    "world: arch_corridor",        # a short run in it: 2 m up the corridor, before the gate
    "initial_pose: {x: 0.0, y: 0.0, theta_deg: 90.0}",
    "goal_pose: {x: 0.0, y: 2.0, theta_deg: 90.0}",
    "controller: {position_tolerance: 0.05, heading_tolerance_deg: 3.0, final_alignment: true}",
    "scanner: {mode: fixed, fixed_pitch_deg: 0.0, field_of_view_deg: 180.0}",
    "ekf: {enabled: true}",
    "navigation: {enabled: true}",
]


def test_navigation_reaches_the_goal_on_the_emulated_robot():
    with EmulatedRobot(load_scenario(scenario_text=SCENARIO)) as robot:
        ports = "hardware: {" + ", ".join(f"{k}: '{v}'" for k, v in robot.ports().items()) + "}"
        scenario = load_scenario(scenario_text=SCENARIO + [ports])
        builder = DiagramBuilder()
        station = builder.AddNamedSystem("station", MakeStation(scenario, hardware=True))
        navigation = builder.AddNamedSystem("navigation", MakeNavigation(scenario))
        ConnectToStation(builder, station, navigation)
        diagram = builder.Build()
        simulator = Simulator(diagram)
        simulator.set_target_realtime_rate(1.0)
        status = navigation.GetOutputPort("planner_status")

        def monitor(context):
            code = int(status.Eval(navigation.GetMyContextFromRoot(context))[0])
            if code in (REACHED, FAILED):
                return EventStatus.ReachedTermination(diagram, "done")
            return EventStatus.DidNothing()

        simulator.set_monitor(monitor)
        try:
            simulator.AdvanceTo(25.0)
        finally:
            stop(station)
        code = int(status.Eval(navigation.GetMyContextFromRoot(simulator.get_context()))[0])
        pose = robot.pose.copy()
    assert code == REACHED, f"planner status {code} at t = {simulator.get_context().get_time()}"
    assert np.hypot(pose[0] - 0.0, pose[1] - 2.0) < 0.15        # the true pose, near the goal
