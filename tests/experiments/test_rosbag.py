"""A navigation run as a rosbag2 bag (docs/rosbag.md), written with rosbags and read back
with another library, Foxglove's mcap and mcap-ros2-support: the topics, their ROS 2 types,
the counts, the stamps, and the values against the run's log and LMS frames."""

import csv
import json
import math
import sys

import numpy as np
import pytest

from bag_reader import estimate_at, read_bag, stamp
from mssr_drake.lms import frame_period
from mssr_drake.scenario import load_scenario


@pytest.fixture(scope="module")
def bag_run(tmp_path_factory):
    from mssr_drake.experiments.navigation import run_navigation, write_navigation_run

    s = load_scenario(scenario_name="navigate")
    s.simulation_duration = 16.0            # the sweep (10 s), then the first metres
    run = run_navigation(s, bag=True)
    out = tmp_path_factory.mktemp("bag")
    row = write_navigation_run(run, out, name="bag", replay=False)
    return run, out, row


def test_the_bag_holds_every_topic_with_its_ros_type_and_count(bag_run):
    from mssr_drake.rosbag import TOPICS

    run, out, row = bag_run
    assert (out / "run" / "metadata.yaml").is_file()
    messages = read_bag(out / "run" / "run.mcap")
    assert set(messages) == set(TOPICS)
    for topic, rows in messages.items():
        assert {name for name, _, _ in rows} == {TOPICS[topic]}, topic
    assert {topic: len(rows) for topic, rows in messages.items()} == row["bag"]["messages"]
    t = run["t"]
    for topic in ("/odom", "/cmd_vel", "/ground_truth"):
        assert len(messages[topic]) == len(t)
    # one /scan per LMS frame, each a frame of the run's
    assert len(messages["/scan"]) == len(run["bag"]["scans"]) > 80
    assert len(messages["/points"]) == 1 and messages["/points"][0][2].width > 10_000


def test_the_stamps_and_values_are_the_logs(bag_run):
    run, out, _ = bag_run
    messages = read_bag(out / "run" / "run.mcap")
    with open(out / "log.csv") as f:
        log = list(csv.DictReader(f))
    t = np.array([float(r["t"]) for r in log])
    odom = messages["/ground_truth"]
    stamps = np.array([stamp(m) for _, _, m in odom])
    np.testing.assert_allclose(stamps, t, atol=1e-9)
    np.testing.assert_allclose([ns * 1e-9 for _, ns, _ in odom], t, atol=1e-9)
    xy = np.array([(m.pose.pose.position.x, m.pose.pose.position.y) for _, _, m in odom])
    np.testing.assert_allclose(xy, [(float(r["x"]), float(r["y"])) for r in log], atol=1e-6)
    velocity = np.array([(m.linear.x, m.angular.z) for _, _, m in messages["/cmd_vel"]])
    np.testing.assert_allclose(velocity, [(float(r["v"]), float(r["omega"])) for r in log],
                               atol=1e-6)
    # map -> odom -> base_link is the estimate
    k = len(log) // 2
    np.testing.assert_allclose(estimate_at(messages, odom[k][1]),
                               (float(log[k]["x_estimate"]), float(log[k]["y_estimate"])),
                               atol=1e-6)


def test_a_scan_is_its_lms_frame(bag_run):
    run, out, _ = bag_run
    messages = read_bag(out / "run" / "run.mcap")
    _, scan = run["bag"]["scans"][40]
    _, ns, msg = messages["/scan"][40]
    assert ns == round(scan.beam_times[0] * 1e9) and msg.header.frame_id == "laser"
    assert msg.angle_min == pytest.approx(scan.angles[0] - math.pi / 2, abs=1e-6)
    assert msg.angle_increment == pytest.approx(scan.angles[1] - scan.angles[0], abs=1e-6)
    ranges = np.asarray(msg.ranges, float)
    expected = np.asarray(scan.ranges, float)
    np.testing.assert_allclose(ranges[np.isfinite(expected)], expected[np.isfinite(expected)],
                               rtol=1e-6)
    # no echo: +inf, an error NaN (REP 117)
    from mssr_drake.lms import ABOVE_MAXIMUM, NO_ECHO, RANGE_MASK

    none = ~np.isfinite(expected)
    echo_less = none & np.isin(np.asarray(scan.words) & RANGE_MASK, (NO_ECHO, ABOVE_MAXIMUM))
    assert np.isposinf(ranges[echo_less]).all() and np.isnan(ranges[none & ~echo_less]).all()
    assert msg.scan_time == pytest.approx(frame_period(run["scenario"].scanner))
    # the laser's tilt at that frame in /tf
    tilts = [tr for _, t_ns, m in messages["/tf"] if t_ns == ns for tr in m.transforms
             if tr.child_frame_id == "laser"]
    q = tilts[0].transform.rotation
    pitch = float(np.mean(scan.pitch))
    assert 2 * math.asin(abs(q.y)) == pytest.approx(abs(pitch), abs=1e-6)


def test_a_map_sweep_is_a_bag_of_its_frames_cloud_and_map(tmp_path):
    """``mssr map --bag``: the standing robot's sweep — every LMS frame, the cloud, the map
    as it grew and as it was saved; no plan (nothing navigates)."""
    from mssr_drake.cli import main
    from mssr_drake.maps import FREE, OCCUPIED, read_known_map
    from mssr_drake.rosbag import TOPICS

    out = tmp_path / "map"
    assert main(["map", "--world", "arch_corridor", "--pose", "0,0,90", "--bag", "--quiet",
                 "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert "run/run.mcap" in summary["files"] and "diagram.svg" in summary["files"]
    messages = read_bag(out / "run" / "run.mcap")
    assert set(messages) == set(TOPICS) - {"/plan"}
    assert {topic: len(rows) for topic, rows in messages.items()} == summary["bag"]["messages"]
    assert len(messages["/scan"]) >= summary["frames"]
    assert messages["/points"][0][2].width == summary["points"]
    truth = np.array([(m.pose.pose.position.x, m.pose.pose.position.y)
                      for _, _, m in messages["/ground_truth"]])
    np.testing.assert_allclose(truth, np.zeros_like(truth), atol=1e-9)     # it stood still
    # the last /map is the saved map.pgm: 100 where it is occupied, 0 free, -1 unknown
    last = messages["/map"][-1][2]
    saved = read_known_map(out / "map.yaml")       # (its rows from the bottom, as /map's)
    grid = np.asarray(last.data, np.int8).reshape(last.info.height, last.info.width)
    assert grid.shape == saved.cells.shape
    np.testing.assert_array_equal(grid == 100, saved.cells == OCCUPIED)
    np.testing.assert_array_equal(grid == 0, saved.cells == FREE)
    assert int(np.sum(grid == 100)) == summary["occupied_cells"]
    assert all(ns >= 0 for rows in messages.values() for _, ns, _ in rows)


@pytest.mark.parametrize("command", [
    ["navigate"], ["map", "--world", "arch_corridor", "--pose", "0,0,90"],
    ["experiment", "fig13"], ["hw", "run"], ["hw", "replay", "RECORDING"]])
def test_a_bag_without_rosbags_is_one_line(monkeypatch, tmp_path, capsys, command):
    """Every ``--bag`` without the ros extra: one line, exit 2, before anything runs (no
    device opened, no folder left)."""
    from mssr_drake.cli import main
    from mssr_drake.errors import MissingExtraError
    from mssr_drake.experiments.navigation import run_navigate

    monkeypatch.setitem(sys.modules, "rosbags", None)
    monkeypatch.setitem(sys.modules, "rosbags.rosbag2", None)
    if command == ["navigate"]:
        with pytest.raises(MissingExtraError, match=r"pip install 'mssr-drake\[ros\]'"):
            run_navigate(tmp_path / "api", bag=True)
        assert not (tmp_path / "api").exists()
    if "RECORDING" in command:
        from mssr_drake.hw.record import SCENARIO, SCENARIO_DEVICE, Recorder
        from mssr_drake.scenario import scenario_to_text

        recorder = Recorder(tmp_path / "run.rec")
        recorder.record(SCENARIO_DEVICE, SCENARIO, scenario_to_text(load_scenario()).encode())
        recorder.close()
        command = [str(tmp_path / "run.rec") if c == "RECORDING" else c for c in command]
    assert main([*command, "--bag", "--quiet", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["mssr: error: --bag needs rosbags: pip install 'mssr-drake[ros]'"]
    assert not (tmp_path / "out").exists()
