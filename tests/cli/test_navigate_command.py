"""mssr navigate: what it refuses, and how a run that cannot reach the goal ends."""

import json

import pytest

from mssr_drake.cli import main


def test_navigate_refuses_a_start_inside_an_obstacle(tmp_path, capsys):
    code = main(["navigate", "--start", "0.9,3.5,0", "--out", str(tmp_path)])
    assert code == 2 and "inside 'arch_gate::" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())             # a refused start leaves no result files


def test_navigate_refuses_a_start_without_room_to_turn(tmp_path, capsys):
    code = main(["navigate", "--start", "2.2,1,90", "--out", str(tmp_path)])
    assert code == 2 and "no room to turn in place" in capsys.readouterr().err


def test_navigate_refuses_a_goal_outside_the_world(tmp_path, capsys):
    code = main(["navigate", "--goal", "0,20,0", "--out", str(tmp_path)])
    assert code == 2 and "outside the world" in capsys.readouterr().err


def test_navigate_reports_an_unreachable_goal(tmp_path, capsys):
    """A goal behind a wall across the corridor: the planner finds no path, the run ends
    early, and the summary says why."""
    world = tmp_path / "closed.sdf"
    world.write_text("""<?xml version="1.0"?>
<sdf version="1.9"><world name="closed">
  <model name="floor"><static>true</static><link name="l">
    <collision name="floor"><pose>0 3 -0.05 0 0 0</pose><geometry><box><size>6 10 0.1</size></box></geometry></collision></link></model>
  <model name="walls"><static>true</static><link name="l">
    <collision name="south"><pose>0 -1.5 1 0 0 0</pose><geometry><box><size>5 0.1 2</size></box></geometry></collision>
    <collision name="north"><pose>0 7.5 1 0 0 0</pose><geometry><box><size>5 0.1 2</size></box></geometry></collision>
    <collision name="west"><pose>-2.5 3 1 0 0 0</pose><geometry><box><size>0.1 9 2</size></box></geometry></collision>
    <collision name="east"><pose>2.5 3 1 0 0 0</pose><geometry><box><size>0.1 9 2</size></box></geometry></collision>
    <collision name="across"><pose>0 3 1 0 0 0</pose><geometry><box><size>5 0.1 2</size></box></geometry></collision>
  </link></model>
</world></sdf>""")  # noqa: E501
    code = main(["navigate", "--world", str(world), "--start", "0,0,90", "--goal", "0,6,90",
                 "--out", str(tmp_path / "out"), "--set", "simulation_duration: 60.0"])
    assert code == 1
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["reached_goal"] is False and summary["planner"] == "no path to the goal"
    assert "no path" in summary["failure"] and summary["time_s"] < 50   # ended early
    assert summary["collisions"] == 0


def test_a_run_out_of_route_time_is_reported_as_such(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["navigate", "--out", str(out), "--set",
                 "navigation: {route_time_factor: 0.5, route_time_slack: 1.0}"])
    run = json.loads((out / "summary.json").read_text())
    assert code != 2 and not run["reached_goal"]
    # planned at the end of the start's sweep (13 s): 0.5 × the plan / 0.5 m/s + 1 s, or
    # later if a replan needed more
    assert run["time_limit_s"] >= 13.0 + run["planned_length_m"] + 1.0 - 0.3
    assert run["time_limit_s"] < 13.0 + 2 * run["planned_length_m"]
    assert run["time_s"] == pytest.approx(run["time_limit_s"], abs=0.1)
    assert "the route's time" in run["failure"] and "the route's time" in capsys.readouterr().err
