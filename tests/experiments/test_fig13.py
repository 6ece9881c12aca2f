"""Fig. 13: navigation through the arch, with and without the 3D scan."""

import json

import numpy as np
import pytest


@pytest.fixture(scope="module")
def fig13(experiment):
    return experiment("fig13", "--bag")


def test_fig13_runs(fig13):
    out, code = fig13
    summary = json.loads((out / "summary.json").read_text())
    runs = {r["name"]: r for r in summary["runs"]}
    assert set(runs) == {"arch", "arch+obstacle", "arch_2d_only"}
    for name in ("arch", "arch+obstacle"):
        r = runs[name]
        assert r["reached_goal"] and r["collisions"] == 0, name
        assert r["min_clearance_m"] > 0.1 and r["time_s"] > 10 and r["path_length_m"] > 7
        # round the gate: the crossbar is in the 3D scan's map
        log = np.genfromtxt(out / name.replace("+", "_") / "log.csv", delimiter=",", names=True)
        crossing = np.abs(log["y"] - 3.5) < 0.2
        assert np.all(np.abs(log["x"][crossing]) > 0.95), name
    assert code == 0
    # 2D only: the map shows the gate open, and the first plan heads through it.
    r = runs["arch_2d_only"]
    assert r["planned_length_m"] == pytest.approx(7.0, abs=0.05)
    first = np.array(r["first_plan"])
    at_gate = np.interp(3.5, first[:, 1], first[:, 0])
    assert abs(at_gate) < 0.6
    assert r["collisions"] > 0 and r["min_clearance_geometry"] == "arch_gate::crossbar"
    for name in ("arch", "arch+obstacle"):
        first = np.array(runs[name]["first_plan"])
        assert abs(np.interp(3.5, first[:, 1], first[:, 0])) > 0.95, name
    assert (out / "fig13.png").read_bytes().startswith(b"\x89PNG")
    html = (out / "arch_obstacle" / "replay.html").read_text()
    assert "<html" in html.lower() and "meshcat" in html.lower()


def test_fig13_bags_each_run(fig13):
    """``--bag``: each run as a rosbag2 bag in its folder, read back with another library
    than the one that wrote it: the summary's counts, a log sample a message."""
    from bag_reader import read_bag
    from mssr_drake.rosbag import TOPICS

    out, _ = fig13
    summary = json.loads((out / "summary.json").read_text())
    for row in summary["runs"]:
        folder = out / row["name"].replace("+", "_")
        assert f"{folder.name}/run/run.mcap" in row["files"]
        messages = read_bag(folder / "run" / "run.mcap")
        assert set(messages) == set(TOPICS), row["name"]
        assert {t: len(m) for t, m in messages.items()} == row["bag"]["messages"]
        log = np.genfromtxt(folder / "log.csv", delimiter=",", names=True)
        assert len(messages["/cmd_vel"]) == len(log)
        end = messages["/ground_truth"][-1][2].pose.pose.position
        assert (end.x, end.y) == pytest.approx((log["x"][-1], log["y"][-1]), abs=1e-6)
        assert len(messages["/plan"]) == row["replans"] + 1
