"""The navigation diagram, built from its two halves and simulated, in a few lines.

    python examples/navigate.py

The station (here the simulated robot in the arch corridor) and the navigation (the
3D scan's map, the EKF, the planner, the potential field, the Lyapunov controller) are
two Drake diagrams joined by port name; the planner takes its goal from the scenario.
Exit status 0 when the robot reaches the goal.
"""

import sys

from pydrake.systems.framework import DiagramBuilder

import mssr_drake as mssr

scenario = mssr.load_scenario(scenario_name="navigate", scenario_text=["stop_at_goal: true"])
builder = DiagramBuilder()
station = builder.AddNamedSystem("station", mssr.MakeStation(scenario))
navigation = builder.AddNamedSystem("navigation", mssr.MakeNavigation(scenario))
print("connected:", ", ".join(mssr.ConnectToStation(builder, station, navigation)))
builder.ExportOutput(navigation.GetOutputPort("planner_status"), "planner_status")
loop = mssr.ClosedLoop(builder.Build(), station, navigation)
simulator = mssr.make_simulator(scenario, loop)     # seeded, at the start, ends at the goal
simulator.AdvanceTo(scenario.simulation_duration)

context = simulator.get_context()
status = mssr.PlannerStatus(*loop.diagram.GetOutputPort("planner_status").Eval(context))
truth = station.GetOutputPort("ground_truth.pose").Eval(station.GetMyContextFromRoot(context))
print(f"t = {context.get_time():.1f} s: {mssr.STATUS_NAMES[int(status.code)]}, the robot at "
      f"x {truth[0]:.2f} m, y {truth[1]:.2f} m")
sys.exit(0 if int(status.code) == mssr.REACHED else 1)
