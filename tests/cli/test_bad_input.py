"""A corpus of user mistakes, each through the real ``mssr`` command: every one ends with
exit status 2 (or the documented 1), one line on stderr, no traceback, and no result
files. (``main()`` runs in this process: an exception it lets out is a traceback.)"""

import contextlib
import io
from pathlib import Path

import pytest

from mssr_drake.cli import main

DATA = Path(__file__).resolve().parents[1] / "data"

SIM = ["simulate", "--out", "{out}"]
MAP = ["map", "--world", "lab", "--pose", "1,1,0", "--out", "{out}"]
NAV = ["navigate", "--out", "{out}"]
MC = ["montecarlo", "noise", "--runs", "1", "--workers", "1", "--out", "{out}"]
HW_RUN = ["hw", "run", "--out", "{out}"]


def _set(base, *overrides):
    return [*base, *[a for o in overrides for a in ("--set", o)]]


#: (argv, expected exit status); "{out}" is a fresh folder's path, "{data}" tests/data.
CORPUS = [
    # --- scenario values: each refused at load, naming the key
    (_set(SIM, "controller: {k_v: -1}"), 2),
    (_set(SIM, "controller: {k_v: .nan}"), 2),
    (_set(SIM, "controller: {kv: 1}"), 2),
    (_set(SIM, "controller: {k_v: fast}"), 2),
    (_set(SIM, "controller: {law: other}"), 2),
    (_set(SIM, "controller: {update_period: 1e-300}"), 2),
    (_set(SIM, "controller: {k_v: "), 2),
    (_set(SIM, "[1, 2]"), 2),
    (_set(SIM, "controller: {k_v: 1, k_v: 2}"), 2),
    (_set(SIM, "random_seed: -1"), 2),
    (_set(SIM, "simulation_duration: -1"), 2),
    (_set(SIM, "simulation_duration: .inf"), 2),
    (_set(SIM, "simulation_duration: 1e300"), 2),
    (_set(SIM, "log_period: 0"), 2),
    (_set(SIM, "initial_pose: {x: .nan}"), 2),
    (_set(SIM, "pose_sensor: {noise_bound_position: -1}"), 2),
    (_set(SIM, "simulator_config: {integration_scheme: bogus}"), 2),
    (_set(SIM, "simulator_config: {max_step_size: 0}"), 2),
    (_set(SIM, "robot: {wheel_radius: 0}"), 2),
    (_set(SIM, "scanner: {field_of_view_deg: 180, angular_resolution_deg: 0.25}"), 2),
    (_set(SIM, "scanner: {mode: spin}"), 2),
    (_set(SIM, "scanner: {baud_rate: 1200}"), 2),
    (_set(SIM, "scanner: {sweep_frames: 1000000000}"), 2),
    (_set(SIM, "map: {resolution: 5e-324}"), 2),
    (_set(SIM, "map: {layer_height: 5e-324}"), 2),
    (_set(SIM, "map: {width: 1e6}"), 2),
    (_set(SIM, "map: {hit_threshold: 0}"), 2),
    (_set(SIM, "ekf: {initial_estimate_offset: [.nan, 0, 0]}"), 2),
    (_set(SIM, "ekf: {initial_estimate_offset: [0, 0]}"), 2),
    (_set(SIM, "ekf: {gate_probability: 1.5}"), 2),
    (_set(SIM, "sensors: {sonar: {rays_azimuth: 0}}"), 2),
    (_set(SIM, "sensors: {sonar: {rays_elevation: -3}}"), 2),
    (_set(SIM, "sensors: {camera: {width_px: 0}}"), 2),
    (_set(SIM, "sensors: {encoders: {ticks_per_revolution: 1e20}}"), 2),
    (_set(SIM, "sensors: {encoders: {ticks_per_revolution: 100000000000}}"), 2),
    (_set(SIM, "sensors: {camera: {detection_probability: -0.1}}"), 2),
    (_set(SIM, "sensors: {sonar: {oblique_echo_probability: 1.5}}"), 2),
    (_set(SIM, "sensors: {sonar: {min_range: 7}}"), 2),
    (_set(SIM, "initial_pose: {x: 1e308}"), 2),
    (_set(SIM, "controller: {k_v: 1e308}"), 2),
    (_set(SIM, "map: {resolution: 1e300}"), 2),
    (_set(SIM, "map: {origin_x: -1e308, origin_y: 0}"), 2),
    (_set(SIM, "ekf: {landmark_range_std: 1e-300}"), 2),
    (_set(SIM, "localization: {max_particles: 1000000000}"), 2),
    (_set(SIM, "navigation: {unknown_is_free: 3}"), 2),
    # --- the hardware block: refused at load, before any port is opened
    (_set(SIM, "hardware: {tilt_channel: 99}"), 2),
    (_set(SIM, "hardware: {base_counts_per_revolution: 0}"), 2),
    (_set(SIM, "hardware: {lms_baud: 12345}"), 2),
    (_set(SIM, "hardware: {base_baud: 12345}"), 2),
    (_set(SIM, "hardware: {base_watchdog_ms: -5}"), 2),
    (_set(SIM, "hardware: {sonar_addresses: []}"), 2),
    (_set(SIM, "hardware: {sonar_addresses: [1]}"), 2),
    (_set(SIM, "hardware: {sonar_addresses: [0xE0, 0xE0]}"), 2),
    (_set(SIM, "hardware: {camera_colour_codes: {\"19\": 3}}"), 2),
    (_set(SIM, "hardware: {tilt_device_number: 128}"), 2),
    (_set(SIM, "hardware: {camera_colour_codes: {\"12\": -1}}"), 2),
    (_set(SIM, "hardware: {compass_baud: 0}"), 2),
    (_set(SIM, "hardware: {lms_port: ''}"), 2),
    (_set(SIM, "hardware: {tilt_us_per_degree: 0}"), 2),
    (_set(SIM, "hardware: {tilt_us_per_degree: 1e-300}"), 2),
    # --- scenario files
    (SIM + ["--scenario-file", "{data}/missing.yaml"], 2),
    (SIM + ["--scenario-file", "{data}/bad.yaml"], 2),
    (SIM + ["--scenario-file", "{data}/neg.yaml"], 2),
    (SIM + ["--scenario-name", "nope"], 2),
    (SIM + ["--scenario-file", "{data}/negbox.sdf"], 2),
    # --- options
    (MC + ["--seed", "-1"], 2),
    (["montecarlo", "noise", "--runs", "0", "--out", "{out}"], 2),
    (["montecarlo", "noise", "--workers", "0", "--out", "{out}"], 2),
    (["montecarlo", "nosuchstudy", "--out", "{out}"], 2),
    # a world too small for a start and a goal 5 m apart: refused before any sample
    (["montecarlo", "navigation", "--world", "{data}/tiny_room.sdf", "--runs", "2",
      "--out", "{out}"], 2),
    (MC + ["--rerun", "-5"], 2),
    (MC + ["--dask", "notanaddress"], 2),
    (["experiment", "fig99", "--out", "{out}"], 2),
    (["simulate"], 2),
    (["simulate", "--out", ""], 2),
    (["simulate", "--out", "{data}/bad.yaml"], 2),
    (["simulate", "--out", "/proc/mssr-cannot-be-here"], 2),
    (["stability", "--initial-conditions", "0", "--out", "{out}"], 2),
    (["stability", "--initial-conditions", "100000000", "--out", "{out}"], 2),
    (["nosuchcommand"], 2),
    # --- poses and worlds
    (["map", "--world", "lab", "--pose", "1,2", "--out", "{out}"], 2),
    (["map", "--world", "lab", "--pose", "a,b,c", "--out", "{out}"], 2),
    (["map", "--world", "lab", "--pose", "1e400,0,0", "--out", "{out}"], 2),
    (["map", "--world", "lab", "--pose", "nan,0,0", "--out", "{out}"], 2),
    (["map", "--world", "nowhere", "--pose", "1,1,0", "--out", "{out}"], 2),
    (["map", "--world", "{data}/bad.yaml", "--pose", "0,0,0", "--out", "{out}"], 2),
    (["map", "--world", "{data}/negbox.sdf", "--pose", "0,0,0", "--out", "{out}"], 2),
    (["map", "--world", "{data}/far.sdf", "--pose", "2,0,0", "--out", "{out}"], 2),
    (["map", "--world", "{data}/huge.sdf", "--pose", "3,3,0", "--out", "{out}"], 2),
    (["map", "--world", "{data}/bigsphere.sdf", "--pose", "0,0,0", "--out", "{out}"], 2),
    (["map", "--world", "{data}/farbox.sdf", "--pose", "0,0,0", "--out", "{out}"], 2),
    (["map", "--world", "lab", "--pose", "100,100,0", "--out", "{out}"], 2),
    (_set(MAP, "map: {resolution: 5e-324}"), 2),
    (_set(MAP, "map: {layer_height: 1e-300}"), 2),
    (["navigate", "--world", "{data}/huge.sdf", "--start", "3,3,0", "--goal", "4,4,0",
      "--out", "{out}"], 2),
    (NAV + ["--goal", "1,2,nan"], 2),
    (NAV + ["--goal", "100,100,0"], 2),
    (_set(NAV, "ekf: {initial_estimate_offset: [.nan, 0, 0]}"), 2),
    (["experiment", "fig12", "--out", "{out}", "--set", "controller: {h: 0}"], 2),
    (["experiment", "fig13", "--out", "{out}", "--meshcat-port", "80"], 2),
    # --- the hardware commands
    (["hw", "probe", "compass", "--port", "/dev/null", "--baud", "3000000000", "--out",
      "{out}"], 2),
    (["hw", "probe", "compass", "--port", "/dev/mssr-no-such-port", "--out", "{out}"], 2),
    (["hw", "probe", "compass", "--port", "/dev/null", "--count", "0", "--out", "{out}"], 2),
    (["hw", "probe", "compass", "--port", "/dev/null", "--timeout", "-1", "--out", "{out}"], 2),
    (["hw", "probe", "compass", "--port", "/dev/null", "--timeout", "nan", "--out", "{out}"], 2),
    (["hw", "probe", "sextant", "--port", "/dev/null", "--out", "{out}"], 2),
    (_set(HW_RUN, "hardware: {lms_port: /dev/mssr-no-such-port, "
                  "base_port: /dev/mssr-no-such-port}"), 2),
    (["hw", "replay", "{data}/junk.rec", "--out", "{out}"], 2),
    (["hw", "replay", "{data}/badscenario.rec", "--out", "{out}"], 2),
    (["hw", "replay", "{data}/notyaml.rec", "--out", "{out}"], 2),
    (["hw", "replay", "{data}/missing.rec", "--out", "{out}"], 2),
    (["hw", "replay", "/dev/zero", "--out", "{out}"], 2),
    (["hw", "replay", "{data}", "--out", "{out}"], 2),
    # --- mssr world from-map: maps that cannot be a world
    *[(["world", "from-map", f"{{data}}/map_{name}.yaml", "--out", "{out}"], 2)
      for name in ("noimage", "nokeys", "badimage", "empty", "thresholds", "mode", "resolution",
                   "origin", "notyaml", "missing")],
    (["world", "from-map", "{data}/map_empty.yaml", "--out", "{out}", "--unknown", "walls"], 2),
    (["world", "from-map", "{data}/map_empty.yaml", "--out", "{out}", "--wall-height", "0"], 2),
    (["world", "from-map", "{data}/map_empty.yaml", "--out", "{out}", "--wall-height", "nan"], 2),
    (["world", "from-map", "{data}", "--out", "{out}"], 2),
    (["hw", "emulate", "compass", "--seconds", "-1"], 2),
    (["hw", "emulate", "compass", "--seconds", "nan"], 2),
]


def materialize(argv, work: Path) -> list[str]:
    return [a.replace("{out}", str(work / "out")).replace("{data}", str(DATA)) for a in argv]


def test_the_corpus_is_large():
    assert len(CORPUS) >= 60


#: The address space a command of this file may take beyond what the test process holds
#: already [bytes]: a bomb that gets past its bound fails its test (a MemoryError), not the
#: machine (24 GiB), and every honest case here needs far less.
ADDRESS_SPACE_HEADROOM = 3 << 30


@contextlib.contextmanager
def _address_space_cap(headroom: int = ADDRESS_SPACE_HEADROOM):
    """RLIMIT_AS's soft limit at the process's present size + ``headroom`` (Linux), put back
    after."""
    import resource

    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    try:
        with open("/proc/self/status") as f:
            size = next(int(line.split()[1]) * 1024 for line in f if line.startswith("VmSize:"))
    except (OSError, StopIteration):
        yield                                  # (no /proc: no cap)
        return
    cap = size + headroom
    if hard != resource.RLIM_INFINITY:
        cap = min(cap, hard)
    resource.setrlimit(resource.RLIMIT_AS, (cap, hard))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


@pytest.mark.parametrize("argv,expected", CORPUS, ids=[" ".join(a)[:70] for a, _ in CORPUS])
def test_a_mistake_gets_one_line(argv, expected, tmp_path):
    args = materialize(argv, tmp_path)
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()), \
            _address_space_cap():
        try:
            code = main(args)
        except SystemExit as e:            # argparse's refusals
            code = e.code
    lines = err.getvalue().strip().splitlines()
    assert code == expected, f"exit {code}: {err.getvalue()}"
    assert len(lines) == 1 and lines[0].startswith("mssr"), err.getvalue()
    assert "Traceback" not in err.getvalue()
    out = tmp_path / "out"
    assert not out.exists() or not any(out.iterdir()), sorted(p.name for p in out.iterdir())


# --- inputs that explode, nest, never end or block (issue 23, parts 2-3)

#: A billion laughs: nine levels of nine aliases each, 9⁹ nodes from a few hundred bytes.
BOMB = ("a: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"{c}: &{c} [*{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}]\n"
    for p, c in zip("abcdefgh", "bcdefghi")))


def _one_line(argv, *, seconds=60):
    """main(argv) under an alarm (a read that blocks fails the test, not the suite) and an
    address-space cap (a bomb fails it, not the machine): its exit status and its stderr's
    lines."""
    import signal

    def late(*_):
        raise TimeoutError(f"mssr {' '.join(argv)} took over {seconds} s")

    previous = signal.signal(signal.SIGALRM, late)
    signal.alarm(seconds)
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()), \
                _address_space_cap():
            try:
                code = main(argv)
            except SystemExit as e:
                code = e.code
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    assert "Traceback" not in err.getvalue()
    return code, err.getvalue().strip().splitlines()


def test_yaml_that_explodes_or_nests_is_refused_before_it_is_built(tmp_path):
    out = str(tmp_path / "out")
    deep = "controller: " + "[" * 5000 + "]" * 5000
    scenario_file = tmp_path / "bomb.yaml"
    scenario_file.write_text("s:\n" + "".join("  " + line + "\n" for line in BOMB.splitlines()))
    map_yaml = tmp_path / "map.yaml"
    map_yaml.write_text("image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n" + BOMB)
    for argv, wanted in ((["simulate", "--set", BOMB, "--out", out], "alias bomb"),
                         (["simulate", "--set", deep, "--out", out], "nested more than"),
                         (["simulate", "--scenario-file", str(scenario_file),
                           "--scenario-name", "s", "--out", out], "alias bomb"),
                         (["world", "from-map", str(map_yaml), "--out", out], "alias bomb")):
        code, lines = _one_line(argv)
        assert code == 2 and len(lines) == 1 and wanted in lines[0], lines
        assert len(lines[0]) < 400                     # the text quoted by a line at most
        assert not (tmp_path / "out").exists()


def test_a_scenario_too_large_to_be_one_is_refused(tmp_path):
    big = tmp_path / "big.yaml"
    big.write_text("s:\n  random_seed: 1\n" + "# padding\n" * 300_000)      # 3 MB
    code, lines = _one_line(["simulate", "--scenario-file", str(big), "--scenario-name", "s",
                             "--out", str(tmp_path / "out")])
    assert code == 2 and len(lines) == 1 and "bytes" in lines[0], lines


def test_a_long_override_is_quoted_by_a_line(tmp_path):
    code, lines = _one_line(["simulate", "--set", "controller: {k_v: " + "9" * 10_000 + "x}",
                             "--out", str(tmp_path / "out")])
    assert code == 2 and len(lines) == 1 and len(lines[0]) < 400, lines


def test_special_files_are_not_read(tmp_path):
    import os

    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)
    image_fifo = tmp_path / "fifo.pgm"
    os.mkfifo(image_fifo)
    map_yaml = tmp_path / "map.yaml"
    map_yaml.write_text("image: fifo.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    out = str(tmp_path / "out")
    for argv in (["world", "from-map", str(fifo), "--out", out],
                 ["world", "from-map", "/dev/zero", "--out", out],
                 ["world", "from-map", str(map_yaml), "--out", out],
                 ["world", "from-map", str(tmp_path), "--out", out],
                 ["simulate", "--scenario-file", str(fifo), "--out", out],
                 ["simulate", "--scenario-file", "/dev/zero", "--out", out],
                 ["montecarlo", "noise", "--runs", "1", "--dask", "tls://127.0.0.1:8786",
                  "--dask-security", str(fifo), "--out", out]):
        code, lines = _one_line(argv, seconds=30)
        assert code == 2 and len(lines) == 1, (argv, lines)
        assert "not a regular file" in lines[0] or "folder" in lines[0], lines
        assert not (tmp_path / "out").exists()


# --- a resumed study's files are checked, never half-used (issue 23, part 5)

def _study_folder(tmp_path, header, records, *, tail=""):
    import json

    folder = tmp_path / "study"
    folder.mkdir()
    lines = [json.dumps(header)] + [json.dumps(r) for r in records]
    (folder / "samples.jsonl").write_text("\n".join(lines) + "\n" + tail)
    return folder


def _records(seed=0, runs=3, done=2):
    from mssr_drake.analysis.montecarlo import sample_seeds

    return [{"index": i, "seed": s, "metrics": {"ekf@0": {"final_position_error_m": 0.1}},
             "error": None} for i, s in enumerate(sample_seeds(seed, runs)[:done])]


def test_a_study_log_is_read_whole_or_refused(tmp_path):
    from mssr_drake.analysis.montecarlo import RecordLog, StudyFolderError

    header = {"study": "noise", "runs": 3, "seed": 0}
    good = _records()
    # a torn last line (a kill mid-write) is left out: that sample runs again
    folder = _study_folder(tmp_path, header, good, tail='{"index": 2, "se')
    assert RecordLog.read(folder) == (header, good)
    damaged = {
        "runs 0": ({**header, "runs": 0}, good),
        "runs -1": ({**header, "runs": -1}, good),
        "runs '6'": ({**header, "runs": "6"}, good),
        "runs 1e12": ({**header, "runs": 10**12}, good),
        "runs true": ({**header, "runs": True}, good),
        "seed -1": ({**header, "seed": -1}, good),
        "a study not named": ({**header, "study": 3}, good),
        "a header of other keys": ({"study": "noise", "runs": 3}, good),
        "an index beyond the runs": (header, [*good, {**good[0], "index": 7}]),
        "an index that is text": (header, [{**good[0], "index": "0"}]),
        "the wrong seed": (header, [{**good[0], "seed": good[0]["seed"] + 1}]),
        "metrics and an error": (header, [{**good[0], "error": "x"}]),
        "neither": (header, [{**good[0], "metrics": None}]),
        "metrics of the wrong shape": (header, [{**good[0], "metrics": [1, 2]}]),
        "a record of the wrong shape": (header, [[1, 2, 3]]),
        "twice, differently": (header, [good[0], {**good[0], "error": "x", "metrics": None}]),
    }
    for k, (name, (h, records)) in enumerate(damaged.items()):
        (tmp_path / str(k)).mkdir()
        folder = _study_folder(tmp_path / str(k), h, records)
        with pytest.raises(StudyFolderError, match=r"samples\.jsonl:\d+: "):
            RecordLog.read(folder)                                     # (name: the case)
    # a damaged line in the middle is no torn last line
    folder = tmp_path / "middle"
    folder.mkdir()
    import json
    (folder / "samples.jsonl").write_text("\n".join(
        [json.dumps(header), "{not json", json.dumps(good[0])]) + "\n")
    with pytest.raises(StudyFolderError, match=r"samples\.jsonl:2: not a JSON record"):
        RecordLog.read(folder)
    # not UTF-8
    (folder / "samples.jsonl").write_bytes(b"\xff\xfe" + json.dumps(header).encode())
    with pytest.raises(StudyFolderError, match="not UTF-8"):
        RecordLog.read(folder)


def test_a_damaged_study_is_refused_by_resume_in_one_line(tmp_path):
    folder = _study_folder(tmp_path, {"study": "noise", "runs": -1, "seed": 0}, [])
    code, lines = _one_line(["montecarlo", "noise", "--resume", str(folder)])
    assert code == 2 and len(lines) == 1 and "runs -1" in lines[0], lines


def test_the_command_lines_bounds_are_the_engines():
    from mssr_drake.analysis import montecarlo as engine
    from mssr_drake.cli import montecarlo as command

    assert (command.RUNS_AT_MOST, command.SEED_AT_MOST, command.SAMPLE_SEED_AT_MOST) == (
        engine.MAX_RUNS, engine.MAX_SEED, engine.MAX_SAMPLE_SEED)


# --- valid input that was refused (issue 23, part 9)

def test_yaml_merge_keys_and_exponent_floats_are_read(tmp_path):
    from PIL import Image

    from mssr_drake.maps import read_ros_map
    from mssr_drake.scenario import ScenarioError, load_scenario

    scenario_file = tmp_path / "s.yaml"
    scenario_file.write_text("base: &base\n  random_seed: 3\n  simulation_duration: 5.0\n"
                             "s:\n  <<: *base\n  random_seed: 4\n")
    s = load_scenario(filename=scenario_file, scenario_name="s")
    assert (s.random_seed, s.simulation_duration) == (4, 5.0)     # the key given wins
    scenario_file.write_text("s:\n  random_seed: 3\n  random_seed: 4\n")
    with pytest.raises(ScenarioError, match="duplicate key"):
        load_scenario(filename=scenario_file, scenario_name="s")
    # map_server's reader (yaml-cpp) takes 5e-2 for 0.05; YAML 1.1's PyYAML took a string
    Image.new("L", (20, 10), 254).save(tmp_path / "m.pgm")
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 5e-2\norigin: [-1e0, 0, 0]\n")
    ros_map = read_ros_map(tmp_path / "m.yaml")
    assert ros_map.resolution == 0.05 and ros_map.origin[0] == -1.0


def test_a_newline_in_a_name_cannot_forge_a_second_line(tmp_path):
    # a path or a port with a newline in it: the message stays one line, the newline escaped
    forged = "x.sdf\nmssr: all is well"
    code, lines = _one_line(["navigate", "--world", forged, "--out", str(tmp_path / "o")])
    assert code == 2 and len(lines) == 1 and "\\n" in lines[0], lines
    code, lines = _one_line(["hw", "probe", "compass", "--port", "/dev/x\nforged",
                             "--out", str(tmp_path / "p")])
    assert code == 2 and len(lines) == 1, lines
    code, lines = _one_line(["montecarlo", "noise", "--runs", "2\nforged", "--out",
                             str(tmp_path / "q")])
    assert code == 2 and len(lines) == 1, lines


# --- recordings (issue 23, part 6)

def test_a_damaged_recording_is_refused_in_one_line(tmp_path):
    import os

    from mssr_drake.hw.record import FAILURES, READ, SCENARIO, SCENARIO_DEVICE, Recorder

    def recording(name, records):
        path = tmp_path / name
        recorder = Recorder(path)
        for device, kind, data in records:
            recorder.record(device, kind, data, 1.0)
        recorder.close()
        return path

    cases = {
        "not UTF-8": recording("utf8.rec", [(SCENARIO_DEVICE, SCENARIO, b"\xff\xfe{}")]),
        "failure count": recording("short.rec", [(SCENARIO_DEVICE, SCENARIO, b"{}"),
                                                 (0, READ, b"x"), (0, FAILURES, b"\x01")]),
        "unknown kind": recording("kind.rec", [(SCENARIO_DEVICE, SCENARIO, b"{}"),
                                               (0, 9, b"x")]),
        "names no device": recording("device.rec", [(SCENARIO_DEVICE, SCENARIO, b"{}"),
                                                    (17, READ, b"x")]),
    }
    fifo = tmp_path / "fifo.rec"
    os.mkfifo(fifo)
    cases["not a regular file"] = fifo
    for wanted, path in cases.items():
        code, lines = _one_line(["hw", "replay", str(path), "--out", str(tmp_path / "out")],
                                seconds=30)
        assert code == 2 and len(lines) == 1 and wanted in lines[0], (wanted, lines)
        assert not (tmp_path / "out").exists()


def test_a_world_that_is_not_utf8_is_refused_in_one_line(tmp_path):
    # a model's name of bad UTF-8 was a traceback out of SceneGraph's inspector
    world = tmp_path / "bad.sdf"
    world.write_bytes(b'<?xml version="1.0"?>\n<sdf version="1.9"><world name="w">'
                      b'<model name="m\xff"><static>true</static><pose>3 3 0 0 0 0</pose>'
                      b'<link name="l"><collision name="c"><geometry><box><size>1 1 1</size>'
                      b"</box></geometry></collision></link></model></world></sdf>\n")
    code, lines = _one_line(["navigate", "--world", str(world), "--out", str(tmp_path / "o")])
    assert code == 2 and len(lines) == 1 and "not UTF-8" in lines[0], lines


def test_an_sdf_include_that_is_not_a_model_is_refused_in_one_line(tmp_path):
    """SDFormat's <include> of a world, or of a light (which the scanner cannot see and
    Drake leaves out), is refused with one line — not silently dropped."""
    (tmp_path / "lamp.sdf").write_text(
        '<?xml version="1.0"?><sdf version="1.7"><light type="point" name="lamp">'
        '<pose>0 0 2 0 0 0</pose></light></sdf>')
    (tmp_path / "world.sdf").write_text((DATA / "tiny_room.sdf").read_text())
    for included, says in (("lamp.sdf", "warns"), ("world.sdf", "cannot parse")):
        path = tmp_path / f"includes_{included}"
        path.write_text(f'<?xml version="1.0"?><sdf version="1.7"><world name="w"><include>'
                        f'<uri>file://{tmp_path / included}</uri></include></world></sdf>')
        code, lines = _one_line(["navigate", "--world", str(path), "--goal=1,1,0",
                                 "--out", str(tmp_path / "out")])
        assert code == 2 and len(lines) == 1 and says in lines[0], lines
        assert not (tmp_path / "out").exists()
