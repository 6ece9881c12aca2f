"""The waypoint sequencer, alone: its pose input fixed, step by step."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from mssr_drake.systems.navigation.waypoints import WaypointSequencer

WAYPOINTS = [[1.0, 0.0, 0.0], [2.0, 0.0, 0.5], [3.0, 1.0, 1.0]]


def test_the_sequencer_moves_on_within_the_tolerance_and_ends_at_the_goal():
    sequencer = WaypointSequencer(waypoints=WAYPOINTS, tolerance=0.2, period=0.1)
    context = sequencer.CreateDefaultContext()
    simulator = Simulator(sequencer, context)
    pose, goal = sequencer.GetInputPort("pose"), sequencer.GetOutputPort("goal_pose")
    index = sequencer.GetOutputPort("waypoint_index")

    def at(xy):
        pose.FixValue(context, [*xy, 0.0])
        simulator.AdvanceTo(context.get_time() + 0.1)
        return int(index.Eval(context)[0]), goal.Eval(context).tolist()

    assert at((0.0, 0.0)) == (0, WAYPOINTS[0])          # far from the first: it stays
    assert at((math.nan, 0.0)) == (0, WAYPOINTS[0])     # a pose that is not one: it stays
    assert at((0.9, 0.1)) == (1, WAYPOINTS[1])          # within 0.2 m: the next one
    assert at((0.9, 0.1)) == (1, WAYPOINTS[1])          # (only from the current one)
    assert at((2.1, 0.0)) == (2, WAYPOINTS[2])
    assert at((3.0, 1.0)) == (2, WAYPOINTS[2])          # the goal: the last, kept


def test_a_sequencer_needs_a_waypoint():
    with pytest.raises(ValueError, match="no waypoints"):
        WaypointSequencer(waypoints=np.zeros((0, 3)), tolerance=0.2, period=0.1)
