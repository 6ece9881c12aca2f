"""A navigation run as a rosbag2 bag (docs/rosbag.md), written with rosbags and read back
with another library, Foxglove's mcap and mcap-ros2-support: the topics, their ROS 2 types,
the counts, the stamps, and the values against the run's log and LMS frames."""

import csv
import math
import sys
from collections import defaultdict

import numpy as np
import pytest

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


def _messages(path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    by_topic = defaultdict(list)
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            by_topic[channel.topic].append((schema.name, message.log_time, decoded))
    return by_topic


def test_the_bag_holds_every_topic_with_its_ros_type_and_count(bag_run):
    from mssr_drake.rosbag import TOPICS

    run, out, row = bag_run
    assert (out / "run" / "metadata.yaml").is_file()
    messages = _messages(out / "run" / "run.mcap")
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
    messages = _messages(out / "run" / "run.mcap")
    with open(out / "log.csv") as f:
        log = list(csv.DictReader(f))
    t = np.array([float(r["t"]) for r in log])
    odom = messages["/ground_truth"]
    stamps = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for _, _, m in odom])
    np.testing.assert_allclose(stamps, t, atol=1e-9)
    np.testing.assert_allclose([ns * 1e-9 for _, ns, _ in odom], t, atol=1e-9)
    xy = np.array([(m.pose.pose.position.x, m.pose.pose.position.y) for _, _, m in odom])
    np.testing.assert_allclose(xy, [(float(r["x"]), float(r["y"])) for r in log], atol=1e-6)
    velocity = np.array([(m.linear.x, m.angular.z) for _, _, m in messages["/cmd_vel"]])
    np.testing.assert_allclose(velocity, [(float(r["v"]), float(r["omega"])) for r in log],
                               atol=1e-6)
    # map -> odom -> base_link is the estimate
    k = len(log) // 2
    tf = {(tr.header.frame_id, tr.child_frame_id): tr
          for _, ns, m in messages["/tf"] if ns == odom[k][1] for tr in m.transforms}

    def planar(tr):
        q = tr.transform.rotation
        return (tr.transform.translation.x, tr.transform.translation.y,
                2 * math.atan2(q.z, q.w))

    a, b = planar(tf[("map", "odom")]), planar(tf[("odom", "base_link")])
    c, s = math.cos(a[2]), math.sin(a[2])
    pose = (a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1])
    np.testing.assert_allclose(pose, (float(log[k]["x_estimate"]), float(log[k]["y_estimate"])),
                               atol=1e-6)


def test_a_scan_is_its_lms_frame(bag_run):
    run, out, _ = bag_run
    messages = _messages(out / "run" / "run.mcap")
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


def test_a_bag_without_rosbags_is_one_line(monkeypatch, tmp_path):
    from mssr_drake.errors import MissingExtraError
    from mssr_drake.experiments.navigation import run_navigate

    monkeypatch.setitem(sys.modules, "rosbags", None)
    monkeypatch.setitem(sys.modules, "rosbags.rosbag2", None)
    with pytest.raises(MissingExtraError, match=r"pip install 'mssr-drake\[ros\]'"):
        run_navigate(tmp_path / "out", bag=True)
    assert not (tmp_path / "out").exists()
