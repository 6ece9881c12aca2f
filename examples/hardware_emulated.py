"""The sim ⇄ hardware swap: one navigation diagram, on the simulated station and then on
the hardware station talking to the six serial devices — here their emulators on
pseudo-terminals, driven by a simulated robot in the same world, in real time.

    python examples/hardware_emulated.py

Only the station changes: ``MakeStation(scenario, hardware=True)`` opens the serial
ports that ``scenario.hardware`` names (on the real robot, /dev/ttyUSB0 and the rest),
behind the same port names. Exit status 0 when both runs reach the goal.
"""

import sys

import numpy as np
from pydrake.systems.framework import DiagramBuilder

import mssr_drake as mssr

# A short drive: 2 m up the arch corridor, navigating on the laser's map with the EKF.
SCENARIO = [
    "world: arch_corridor",
    "initial_pose: {x: 0.0, y: 0.0, theta_deg: 90.0}",
    "goal_pose: {x: 0.0, y: 2.0, theta_deg: 90.0}",
    "controller: {position_tolerance: 0.05, heading_tolerance_deg: 3.0, final_alignment: true}",
    "scanner: {mode: fixed, fixed_pitch_deg: 0.0, field_of_view_deg: 180.0}",
    "ekf: {enabled: true}",
    "navigation: {enabled: true}",
    "stop_at_goal: true",
]


def closed_loop(scenario, *, hardware: bool) -> mssr.ClosedLoop:
    """The same navigation diagram on either station."""
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", mssr.MakeStation(scenario, hardware=hardware))
    navigation = builder.AddNamedSystem("navigation", mssr.MakeNavigation(scenario))
    mssr.ConnectToStation(builder, station, navigation)
    builder.ExportOutput(navigation.GetOutputPort("planner_status"), "planner_status")
    builder.ExportOutput(navigation.GetOutputPort("pose_estimate"), "pose_estimate")
    return mssr.ClosedLoop(builder.Build(), station, navigation, hardware=hardware)


def drive(scenario, *, hardware: bool):
    """Runs to the goal (in real time on hardware); returns (status, estimate, time)."""
    loop = closed_loop(scenario, hardware=hardware)
    simulator = mssr.make_simulator(scenario, loop, realtime=hardware)
    try:
        simulator.AdvanceTo(25.0)
    finally:
        if hardware:
            mssr.stop_base(loop.station)         # whatever happened: a zero command to the base
    context = simulator.get_context()
    status = mssr.PlannerStatus(*loop.diagram.GetOutputPort("planner_status").Eval(context))
    estimate = loop.diagram.GetOutputPort("pose_estimate").Eval(context)
    return int(status.code), estimate, context.get_time()


def report(name, code, estimate, t):
    print(f"{name}: {mssr.STATUS_NAMES[code]} after {t:.1f} s, the EKF's estimate "
          f"x {estimate[0]:.3f} m, y {estimate[1]:.3f} m, θ {np.degrees(estimate[2]):.1f}°")


if __name__ == "__main__":
    simulated = drive(mssr.load_scenario(scenario_text=SCENARIO), hardware=False)
    report("simulated station", *simulated)
    with mssr.EmulatedRobot(mssr.load_scenario(scenario_text=SCENARIO)) as robot:
        ports = ", ".join(f"{device}: '{path}'" for device, path in robot.ports().items())
        print(f"the emulated devices: {ports}")
        scenario = mssr.load_scenario(scenario_text=SCENARIO + ["hardware: {" + ports + "}"])
        hardware = drive(scenario, hardware=True)
        truth = robot.pose.copy()
    report("hardware station", *hardware)
    print(f"the emulated robot's true pose: x {truth[0]:.3f} m, y {truth[1]:.3f} m")
    sys.exit(0 if simulated[0] == mssr.REACHED and hardware[0] == mssr.REACHED else 1)
