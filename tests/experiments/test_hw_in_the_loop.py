"""Hardware in the loop: the navigation diagram, unchanged, on the hardware station, against
the six emulators over pseudo-terminals driven by a simulated robot, in real time."""

import numpy as np
import pytest

from mssr_drake.diagram import build_closed_loop, make_simulator
from mssr_drake.hw.emulators.robot import EmulatedRobot
from mssr_drake.hw.station import stop
from mssr_drake.messages import REACHED, PlannerStatus, SafetyStatus
from mssr_drake.scenario import load_scenario
from polling import advance_until, poll_until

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
        loop = build_closed_loop(scenario, hardware=True)    # the simulations' own builder
        simulator = make_simulator(scenario, loop, realtime=True)   # ends at the goal
        try:
            simulator.AdvanceTo(25.0)
        finally:
            stop(loop.station)
        status = loop.diagram.GetOutputPort("planner_status").Eval(simulator.get_context())
        code = int(PlannerStatus(*status).code)
        pose = robot.pose.copy()
    assert code == REACHED, f"planner status {code} at t = {simulator.get_context().get_time()}"
    assert np.hypot(pose[0] - 0.0, pose[1] - 2.0) < 0.15        # the true pose, near the goal


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A 4 s run on the emulated robot, recorded: (its summary, the recording's path)."""
    from mssr_drake.experiments.hardware import run_hardware

    tmp_path = tmp_path_factory.mktemp("recorded")
    short = SCENARIO + ["simulation_duration: 4.0"]
    with EmulatedRobot(load_scenario(scenario_text=short)) as robot:
        ports = "hardware: {" + ", ".join(f"{k}: '{v}'" for k, v in robot.ports().items()) + "}"
        live = run_hardware(load_scenario(scenario_text=short + [ports]), tmp_path / "live",
                            record=tmp_path / "run.rec", bag=True)
    live["out"] = tmp_path / "live"
    return live, tmp_path / "run.rec"


def test_a_recorded_run_replays_to_the_same_estimates(recorded, tmp_path):
    """``--record`` keeps every port's bytes; the replay, through the same diagram, gives
    the very estimates of the live run."""
    from mssr_drake.experiments.hardware import replay_recording
    from mssr_drake.hw.record import read_recording

    live, recording = recorded
    assert live["time_s"] > 3.9
    assert live["scheduling"] == "not asked"       # (no --realtime-priority)
    assert set(live["devices"]) == {"scanner", "tilt", "base", "compass", "sonar", "camera"}
    # (a loaded machine's real-time loop, catching up after a stall, sends two queries at
    # once, and the second's counts read as a wheel too fast for the time between them: the
    # base system drops such an answer and holds the speeds, as it is made to — one or two
    # in a 4 s run at most, none on a quiet machine)
    assert live["devices"]["base"]["implausible"] <= 2
    (tmp_path / "run.rec").write_bytes(recording.read_bytes())
    records = read_recording(tmp_path / "run.rec")
    assert {r[1] for r in records} >= {0, 1, 2, 3, 4, 5}
    replayed = replay_recording(tmp_path / "run.rec", tmp_path / "replay")
    np.testing.assert_array_equal(replayed["estimates"], live["estimates"])
    moved = np.hypot(*(live["estimates"][-1, :2] - live["estimates"][0, :2]))
    assert moved > 0.1                                   # it did drive
    # The command does the same, from the file alone (the scenario is in it).
    import json

    from mssr_drake.cli import main
    # (its exit status the run's own: 1, the 4 s run did not reach its goal, as hw run said)
    assert not live["reached_goal"]
    assert main(["hw", "replay", str(tmp_path / "run.rec"), "--bag",
                 "--out", str(tmp_path / "cli")]) == 1
    summary = json.loads((tmp_path / "cli" / "summary.json").read_text())
    assert summary["final_estimate"] == [float(v) for v in live["estimates"][-1]]
    assert summary["figures"] == ["trajectory.png"]
    assert (tmp_path / "cli" / "trajectory.png").read_bytes()[:4] == b"\x89PNG"
    _check_hardware_bag(tmp_path / "cli", summary)
    _check_hardware_bag(live["out"], live)                # hw run --bag, live
    # A killed run leaves a readable file: a torn last record is left out.
    data = (tmp_path / "run.rec").read_bytes()
    (tmp_path / "torn.rec").write_bytes(data[:-3])
    assert len(read_recording(tmp_path / "torn.rec")) == len(records) - 1


def _check_hardware_bag(out, summary) -> None:
    """``hw replay --bag``: the replayed run as a bag (read with another library than the
    writer's) — the devices' topics, no truth (a robot has none), the log's samples."""
    from bag_reader import estimate_at, read_bag, stamp
    from mssr_drake.rosbag import TOPICS

    messages = read_bag(out / "run" / "run.mcap")
    # (a fixed scanner makes no 3D sweep: no /points; nothing knows the true pose)
    assert set(messages) == set(TOPICS) - {"/ground_truth", "/points"}
    assert {t: len(m) for t, m in messages.items()} == summary["bag"]["messages"]
    log = np.genfromtxt(out / "log.csv", delimiter=",", names=True)
    assert len(messages["/cmd_vel"]) == len(messages["/odom"]) == len(log)
    np.testing.assert_allclose([stamp(m) for _, _, m in messages["/odom"]], log["t"], atol=1e-6)
    np.testing.assert_allclose([(m.linear.x, m.angular.z) for _, _, m in messages["/cmd_vel"]],
                               np.column_stack([log["v"], log["omega"]]), atol=1e-6)
    k = len(log) - 1
    np.testing.assert_allclose(estimate_at(messages, messages["/odom"][k][1]),
                               (log["x"][k], log["y"][k]), atol=1e-6)
    assert len(messages["/scan"]) > 20 and len(messages["/sonar"]) > 10
    assert not any(tr.child_frame_id == "base_link_truth"
                   for _, _, m in messages["/tf"] for tr in m.transforms)


@pytest.mark.parametrize("stop, code", [("int", 130), ("term", 143)])
def test_a_replay_stopped_half_way_is_no_finished_run(recorded, tmp_path, monkeypatch, stop,
                                                       code):
    # Ctrl-C or SIGTERM during a replay: its files are written, the folder stays marked
    # unfinished and the command exits 130 or 143 (it said 0, a finished run's)
    from mssr_drake.cli import INCOMPLETE, main
    from mssr_drake.cli.session import Terminated
    from mssr_drake.experiments import hardware

    def stopped(*args, **kwargs):
        raise Terminated() if stop == "term" else KeyboardInterrupt()

    monkeypatch.setattr(hardware, "advance", stopped)
    _, recording = recorded
    out = tmp_path / "replay"
    assert main(["hw", "replay", str(recording), "--out", str(out), "--quiet"]) == code
    assert (out / INCOMPLETE).is_file()
    assert '"ended": "interrupted"' in (out / "summary.json").read_text()


def _rewrite(records, path, change):
    """The recording ``records`` with ``change(device, kind, data)`` applied to each record's
    bytes (the first record it changes, only), written to ``path``."""
    from mssr_drake.hw.record import Recorder

    recorder, changed = Recorder(path), False
    for t, device, kind, data in records:
        if not changed:
            new = change(device, kind, data)
            changed = new is not None
            data = new if changed else data
        recorder.record(device, kind, data, t)
    recorder.close()
    assert changed


def _corrupt_count(device, kind, data):
    """One digit more in the first encoder count of a ?C answer (C=1020:1030 -> C=91020:1030)."""
    from mssr_drake.hw.record import DEVICE_NAMES, READ

    at = data.find(b"C=")
    if device >= len(DEVICE_NAMES) or DEVICE_NAMES[device] != "base" or kind != READ \
            or at < 0 or not data[at + 2:at + 6].isdigit():       # a count of 4 digits or more
        return None
    return data[:at + 2] + b"9" + data[at + 2:]


def _corrupt_scan(records):
    """A change for :func:`_rewrite`: two bits the CRC cannot see (bit 1 of a range word's
    low byte, bit 2 of its high byte: 1026 mm) in the 20th whole B0 telegram read (or the
    middle one of fewer: on a loaded machine the reads split more telegrams), in the middle
    of a surface."""
    whole = sum(_whole_scan(device, kind, data) is not None for _, device, kind, data in records)
    assert whole >= 2, f"the recording holds {whole} whole LMS telegrams in one read"
    pick = min(20, whole // 2)
    seen = 0

    def change(device, kind, data):
        nonlocal seen
        frame = _whole_scan(device, kind, data)
        if frame is None:
            return None
        seen += 1
        return _blind_flip(data, *frame) if seen == pick else None

    return change


def _whole_scan(device, kind, data):
    """(start, end) of a whole B0 telegram in an LMS read record, or None."""
    from mssr_drake.hw import lms2xx as lms
    from mssr_drake.hw.record import DEVICE_NAMES, READ

    if device >= len(DEVICE_NAMES) or DEVICE_NAMES[device] != "lms" or kind != READ:
        return None
    at = data.find(b"\x02\x80")
    if at < 0 or len(data) < at + 7:
        return None
    end = at + 4 + (data[at + 2] | data[at + 3] << 8) + 2
    if end > len(data) or data[at + 4] != lms.REPLY_MEASURED:
        return None
    return at, end


def _blind_flip(data, at, end):
    from mssr_drake.hw import lms2xx as lms

    frame = bytearray(data[at:end])
    words = lms.decode_measured_values(lms.decode_telegram(bytes(frame), reply=True)).words
    d = words.astype(int) & 0x1FFF
    smooth = [j for j in range(3, len(d) - 3) if d[j] < 6000
              and np.ptp(d[j - 2:j + 3]) < 60]
    beam = smooth[len(smooth) // 2]
    frame[7 + 2 * beam] ^= 1 << 1
    frame[8 + 2 * beam] ^= 1 << 2
    lms.decode_telegram(bytes(frame), reply=True)          # the CRC still passes
    return data[:at] + bytes(frame) + data[end:]


@pytest.mark.parametrize("corrupt, device", [(lambda records: _corrupt_count, "base"),
                                             (_corrupt_scan, "scanner")])
def test_one_corrupted_count_or_scan_moves_the_estimate_less_than_a_centimetre(
        recorded, tmp_path, corrupt, device):
    """The recorded run, replayed with one corrupted answer in it — a Roboteq count with one
    digit more (3451 rad/s, read as it is), or an LMS frame with two flipped bits its CRC
    misses (a range 1.03 m off) — gives estimates within 1 cm of the run's own, all along;
    the device counts what it refused."""
    from mssr_drake.experiments.hardware import replay_recording
    from mssr_drake.hw.record import read_recording

    live, recording = recorded
    records = read_recording(recording)
    _rewrite(records, tmp_path / "bad.rec", corrupt(records))
    replayed = replay_recording(tmp_path / "bad.rec", tmp_path / "replay")
    est, clean = replayed["estimates"], live["estimates"]
    assert est.shape == clean.shape
    assert np.max(np.hypot(*(est[:, :2] - clean[:, :2]).T)) < 0.01
    assert np.max(np.abs(est[:, 2] - clean[:, 2])) < 0.01
    counters = replayed["devices"][device]
    assert counters.get("implausible", 0) + counters.get("beams_dropped", 0) >= 1


def test_a_scanner_that_stops_stops_the_robot():
    """Safety: the LMS goes quiet mid-drive; the watchdog ramps the base to a standstill."""
    far = SCENARIO[:2] + ["goal_pose: {x: 0.0, y: 6.0, theta_deg: 90.0}"] + SCENARIO[3:]
    with EmulatedRobot(load_scenario(scenario_text=far)) as robot:
        ports = "hardware: {" + ", ".join(f"{k}: '{v}'" for k, v in robot.ports().items()) + "}"
        scenario = load_scenario(scenario_text=far + [ports])
        loop = build_closed_loop(scenario, hardware=True)
        navigation = loop.navigation
        simulator = make_simulator(scenario, loop, realtime=True)
        try:
            simulator.AdvanceTo(3.0)
            advance_until(simulator, lambda root: any(abs(r) > 0 for r in robot.base.rpm))
            assert any(abs(r) > 0 for r in robot.base.rpm)          # driving
            robot.lms.streaming = False                             # the scanner goes quiet
            # 0.5 s watchdog + 1 s ramp at 0.5 m/s² (+ margin), then until it stood
            simulator.AdvanceTo(simulator.get_context().get_time() + 2.5)
            context = navigation.GetMyContextFromRoot(simulator.get_context())
            status = navigation.GetOutputPort("safety_status")
            advance_until(simulator, lambda root: SafetyStatus(*status.Eval(context)).watchdog
                          == 1.0 and robot.base.rpm == [0.0, 0.0])
            safety = SafetyStatus(*navigation.GetOutputPort("safety_status").Eval(context))
            assert safety.watchdog == 1.0
            assert robot.base.rpm == [0.0, 0.0]
        finally:
            stop(loop.station)


def test_killing_the_control_process_stops_the_base_and_leaves_a_readable_recording(tmp_path):
    """kill -9 the `mssr hw run` process mid-drive: no code of ours runs any more, the
    Roboteq's serial watchdog stops the motors by itself, and the recording reads back."""
    import os
    import signal
    import subprocess
    import sys
    import time

    from mssr_drake.hw.record import read_recording

    far = SCENARIO[:2] + ["goal_pose: {x: 0.0, y: 6.0, theta_deg: 90.0}"] + SCENARIO[3:]
    with EmulatedRobot(load_scenario(scenario_text=far)) as robot:
        ports = "hardware: {" + ", ".join(f"{k}: '{v}'" for k, v in robot.ports().items()) + "}"
        sets = sum((["--set", s] for s in far + [ports]), [])
        child = subprocess.Popen([sys.executable, "-m", "mssr_drake.cli", "hw", "run",
                                  "--record", str(tmp_path / "run.rec"),
                                  "--out", str(tmp_path / "out"), *sets],
                                 stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        deadline = time.monotonic() + 60
        while not any(abs(r) > 0 for r in robot.base.rpm):
            assert child.poll() is None, child.stderr.read().decode()[-2000:]
            assert time.monotonic() < deadline, "the robot never drove"
            time.sleep(0.05)
        time.sleep(0.5)
        os.kill(child.pid, signal.SIGKILL)
        killed = time.monotonic()
        child.wait()
        poll_until(lambda: robot.base.stopped_by_watchdog)
        assert robot.base.stopped_by_watchdog and robot.base.rpm == [0.0, 0.0]
        assert robot.base.stop_time - killed < 0.2 + 0.05          # the 200 ms watchdog
    records = read_recording(tmp_path / "run.rec")
    assert len(records) > 100


def test_the_hardware_sweep_maps_what_the_simulated_one_does():
    """The tilt moves in step with the scans: a standing 3D sweep through the hardware
    station (on the emulated robot) gives the map the simulated station's sweep gives."""
    sweep = ["world: arch_corridor", "initial_pose: {x: 0.0, y: 0.0, theta_deg: 90.0}",
             "goal_pose: {x: 0.0, y: 0.0, theta_deg: 90.0}", "stop_at_goal: false",
             "scanner: {mode: sweep, field_of_view_deg: 180.0, range_noise_std: 0.0, "
             "range_bias_bound: 0.0}",                  # the paper's 81 frames in 10 s
             "simulation_duration: 10.5"]
    simulated = load_scenario(scenario_text=sweep)
    loop = build_closed_loop(simulated)
    sim = make_simulator(simulated, loop)
    sim.AdvanceTo(10.5)
    grid_sim = loop.navigation.GetOutputPort("navigation_map").Eval(
        loop.navigation.GetMyContextFromRoot(sim.get_context()))
    with EmulatedRobot(simulated) as robot:
        ports = "hardware: {" + ", ".join(f"{k}: '{v}'" for k, v in robot.ports().items()) + "}"
        scenario = load_scenario(scenario_text=sweep + [ports])
        loop = build_closed_loop(scenario, hardware=True)      # the goal source included
        navigation = loop.navigation
        simulator = make_simulator(scenario, loop, realtime=True)
        try:
            simulator.AdvanceTo(10.5)
        finally:
            stop(loop.station)
        nav_context = navigation.GetMyContextFromRoot(simulator.get_context())
        grid_hw = navigation.GetOutputPort("navigation_map").Eval(nav_context)
        cloud = navigation.GetOutputPort("point_cloud").Eval(nav_context)
    # The sweep's frames came: 76–80 of its 81 projector updates got a new frame here, down to
    # 62 on a loaded two-core machine (the emulator's thread shares this process's GIL, and
    # a frame that comes late misses its update); the maps below say whether they were right.
    assert cloud.frames >= 55
    from mssr_drake.systems.navigation.planner_math import dilate

    occ_sim, occ_hw = grid_sim.occupied(), grid_hw.occupied()
    assert occ_sim.sum() > 20 and occ_hw.sum() > 20
    # Each map's occupied cells lie within a cell of the other's (the frames' timing and
    # pitches differ a little: the servo's, the line's).
    near_sim, near_hw = dilate(occ_sim, 1.5), dilate(occ_hw, 1.5)
    assert np.mean(near_hw[occ_sim]) > 0.6       # real time: the frames' pitches and times vary
    # The sweep really tilted: the gate's crossbar (0.85–1.0 m, over the posts' gap) is in
    # the band map, which a scanner left level at 0.40 m could never put there; and what
    # only the hardware sweep marks lies, mostly, on the gate.
    xs, ys = grid_hw.cell_centres()
    X, Y = np.meshgrid(xs, ys)
    assert np.sum(occ_hw & (np.abs(X) < 0.7) & (np.abs(Y - 3.5) < 0.15)) >= 5
    rows, _ = np.nonzero(occ_hw & ~near_sim)
    assert np.sum(np.abs(ys[rows] - 3.5) >= 0.15) <= 0.1 * occ_hw.sum()
