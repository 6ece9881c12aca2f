import dataclasses as dc
import math
import re
import types
import typing
from pathlib import Path

import pytest

from mssr_drake.cli import main
from mssr_drake.scenario import (
    DEFAULT_SCENARIO_FILE,
    SIMULATOR_CONFIG_FIELDS,
    Scenario,
    ScenarioError,
    bounds_of,
    load_scenario,
)


def test_default_scenario_is_the_paper_and_assumed_values():
    s = load_scenario()
    assert isinstance(s, Scenario)
    assert s.goal_pose.to_vector() == pytest.approx([2.0, 2.0, math.pi / 2])
    assert s.controller.law == "corrected"
    assert s.robot.wheel_radius == 0.08 and s.robot.wheel_base == 0.40
    assert s.simulator_config.integration_scheme == "runge_kutta3"


@pytest.mark.parametrize("name, theta", [("fig12_30", 30), ("fig12_60", 60), ("fig12_90", 90)])
def test_fig12_scenarios(name, theta):
    s = load_scenario(scenario_name=name)
    assert s.initial_pose.to_vector() == [0.0, 0.0, 0.0]
    assert (s.goal_pose.x, s.goal_pose.y, s.goal_pose.theta_deg) == (2.0, 2.0, theta)


def test_overrides_apply_in_order():
    s = load_scenario(scenario_text=["controller: {k_v: 0.3}", "controller: {k_alpha: 3.0}",
                                     "robot: {wheel_base: 0.5}"])
    assert (s.controller.k_v, s.controller.k_alpha, s.robot.wheel_base) == (0.3, 3.0, 0.5)
    assert s.controller.h == 4.0  # untouched keys keep the file's value


def test_scenario_file_of_the_users_own(tmp_path):
    f = tmp_path / "mine.scenarios.yaml"
    f.write_text("mine:\n  robot: {wheel_radius: 0.1}\n"
                 "  goal_pose: {x: 1, y: -1, theta_deg: -45}\n")
    s = load_scenario(filename=f, scenario_name="mine")
    assert s.robot.wheel_radius == 0.1
    assert s.goal_pose.to_vector() == pytest.approx([1, -1, -math.pi / 4])


@pytest.mark.parametrize("text, key", [
    ("controller: {kv: 1}", "controller.kv: unknown key"),
    ("robot: {wheel_radius: abc}", "robot.wheel_radius: expected a number"),
    ("random_seed: 1.5", "random_seed: expected an integer"),
    ("stop_at_goal: 3", "stop_at_goal: expected true or false"),
    ("goal_pose: [1, 2]", "goal_pose: expected a mapping"),
    ("simulator_config: {max_stepsize: 1}", "simulator_config.max_stepsize: unknown key"),
    ("controller: {k_v: -1}", "controller.k_v must be > 0"),
    ("controller: {k_alpha: 0}", "controller.k_alpha must be > 0"),
    ("controller: {h: .nan}", "controller.h must be finite"),
    ("robot: {max_wheel_speed: -3}", "robot.max_wheel_speed must be > 0"),
    ("pose_sensor: {noise_bound_position: -0.1}", "pose_sensor.noise_bound_position must be >= 0"),
    ("controller: {law: maybe}", "controller.law must be one of"),
    ("simulator_config: {integration_scheme: rk9}", "simulator_config.integration_scheme must be"),
    ("controller: {k_v: [1", "not valid YAML"),
    ("ekf: {enabled: true}", "ekf.enabled needs a world"),
])
def test_bad_input_is_refused_naming_the_key(text, key):
    with pytest.raises(ScenarioError) as e:
        load_scenario(scenario_text=text)
    message = str(e.value)
    assert key in message
    assert "\n" not in message


def test_unknown_scenario_name_lists_the_names():
    with pytest.raises(ScenarioError, match="no scenario named 'nope'.*fig12_30"):
        load_scenario(scenario_name="nope")


def test_bad_key_in_the_file_names_file_scenario_and_key(tmp_path):
    f = tmp_path / "bad.scenarios.yaml"
    f.write_text("broken:\n  controller:\n    k_v: 0.5\n    gain: 2\n")
    with pytest.raises(ScenarioError,
                       match=r"bad.scenarios.yaml \[broken\]: controller.gain: unknown key"):
        load_scenario(filename=f, scenario_name="broken")


def test_missing_file():
    with pytest.raises(ScenarioError, match="scenario file not found"):
        load_scenario(filename="/nonexistent/x.yaml")


def test_cli_prints_one_line_and_exits_2(capsys, tmp_path):
    code = main(["simulate", "--out", str(tmp_path), "--set", "controller: {k_v: -2}"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("mssr: error: ") and err.count("\n") == 1
    assert "controller.k_v must be > 0" in err
    assert "Traceback" not in err
    assert not (tmp_path / "summary.json").exists()


def test_default_scenario_file_ships_with_the_package():
    assert DEFAULT_SCENARIO_FILE.is_file()


def test_yaml_1_2_floats_and_empty_overrides():
    assert load_scenario(scenario_text="controller: {k_v: 1e-3}").controller.k_v == 1e-3
    assert load_scenario(scenario_text=["", "controller: {h: 2}"]).controller.h == 2.0


def test_empty_scenario_is_the_defaults(tmp_path):
    f = tmp_path / "e.scenarios.yaml"
    f.write_text("empty:\n")
    s = load_scenario(filename=f, scenario_name="empty")
    default = Scenario()
    assert (s.controller, s.robot, s.goal_pose, s.pose_sensor) == (
        default.controller, default.robot, default.goal_pose, default.pose_sensor)


def test_a_bad_override_is_blamed_on_the_override():
    with pytest.raises(ScenarioError, match=r"^override 'controller: \{k_v: -1\}': controller.k_v"):
        load_scenario(scenario_text="controller: {k_v: -1}")


@pytest.mark.parametrize("text, message", [
    ("random_seed: -1", "random_seed must be in"),
    ("random_seed: 4294967296", "random_seed must be in"),
    ("simulator_config: {accuracy: -1}", "simulator_config.accuracy must be >= 0"),
    ("controller: {k_v: 1}\ncontroller: {h: 1}", "duplicate key 'controller'"),
])
def test_more_refusals(text, message):
    with pytest.raises(ScenarioError, match=message):
        load_scenario(scenario_text=text)


def test_unreadable_scenario_file(tmp_path):
    f = tmp_path / "bin.yaml"
    f.write_bytes(b"\xff\xfe\x00bad")
    with pytest.raises(ScenarioError, match="cannot read"):
        load_scenario(filename=f)


@pytest.mark.parametrize("argv, message", [
    (["stability", "--initial-conditions", "-5"], None),
    (["experiment", "fig12", "--set", "goal_pose: {x: 1}"], "fig12 runs the paper's start"),
])
def test_cli_usage_errors_have_no_traceback(argv, message, tmp_path, capsys):
    with pytest.raises(SystemExit) if message is None else _no_raise():
        code = main(argv + ["--out", str(tmp_path / "o")])
        assert code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    if message:
        assert message in err


def test_cli_out_is_a_file(tmp_path, capsys):
    out = tmp_path / "file"
    out.write_text("x")
    assert main(["simulate", "--out", str(out)]) == 2
    assert "exists and is not a folder" in capsys.readouterr().err


class _no_raise:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


# --- every number bounded beside its field (issue: sizes and magnitudes bounded)
#: Numbers whose rules are hand-written (a list's items against a set, a dict's values).
HAND_WRITTEN = {"hardware.sonar_addresses", "hardware.camera_colour_codes"}


def _number_type(hint) -> bool:
    """float or int, optional or a list of them."""
    args = typing.get_args(hint)
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        return any(_number_type(a) for a in args if a is not type(None))
    if typing.get_origin(hint) in (list, dict):
        return any(_number_type(a) for a in args)
    return hint in (float, int)


def _numeric_fields(cls=Scenario, prefix=""):
    """(key, dc.Field) of every number of the tree, the nested dataclasses walked."""
    hints = typing.get_type_hints(cls)
    for f in dc.fields(cls):
        hint = hints[f.name]
        item = typing.get_args(hint)[0] if typing.get_origin(hint) is list else hint
        if dc.is_dataclass(item):
            yield from _numeric_fields(item, f"{prefix}{f.name}.")
        elif _number_type(hint):
            yield f"{prefix}{f.name}", f


def test_every_number_of_the_tree_has_bounds_and_a_unit():
    keys = dict(_numeric_fields())
    assert len(keys) > 150 and "controller.k_v" in keys and "waypoints.x" in keys
    unbounded = [k for k, f in keys.items() if k not in HAND_WRITTEN and bounds_of(f.metadata)
                 is None]
    assert not unbounded, unbounded
    for key, f in keys.items():
        bounds = bounds_of(f.metadata)
        if bounds is None:
            continue
        assert bounds.unit or "choices" in f.metadata, key
        assert math.isfinite(bounds.low) and math.isfinite(bounds.high), key
        default = f.default if f.default is not dc.MISSING else f.default_factory()
        for value in default if isinstance(default, list) else [default]:
            assert value is None or bounds.admits(value), (key, value)
    for name in ("max_step_size", "accuracy", "start_time", "target_realtime_rate"):
        assert bounds_of(SIMULATOR_CONFIG_FIELDS[name]) is not None, name


def _override(key: str, value) -> str:
    head, *rest = key.split(".")
    text = repr(value)
    for part in reversed(rest):
        text = f"{{{part}: {text}}}"
    return f"{head}: {text}"


#: A context in which a key's bound alone decides (a map small enough at its finest).
SMALL_MAP = "map: {width: 1.0, height: 1.0, height_band_min: 0.8, height_band_max: 0.81}"


@pytest.mark.parametrize("key, low, high", [
    ("controller.update_period", 1e-4, 10.0),
    ("map.resolution", 1e-3, 100.0),
    ("map.hit_threshold", 1, 1_000_000),
    ("initial_pose.x", -1e6, 1e6),
    ("goal_pose.theta_deg", -1080.0, 1080.0),
    ("sensors.camera.detection_probability", 0.0, 1.0),
    ("sensors.sonar.rays_azimuth", 1, 1000),
    ("scanner.max_range", 0.1, 8.0),
    ("ekf.landmark_range_std", 1e-4, 10.0),
    ("localization.lost_frames", 1, 1_000_000),
    ("hardware.tilt_channel", 0, 23),
    ("hardware.tilt_centre_us", 500.0, 2500.0),
    ("robot.wheel_radius", 1e-3, 10.0),
])
def test_a_bound_is_accepted_and_just_beyond_it_refused(key, low, high):
    for bound, beyond in ((low, -1), (high, 1)):
        load_scenario(scenario_text=[SMALL_MAP, _override(key, bound)])
        outside = (bound + beyond if isinstance(bound, int)
                   else math.nextafter(bound, beyond * math.inf))
        with pytest.raises(ScenarioError, match=rf"{re.escape(key)} must be "):
            load_scenario(scenario_text=[SMALL_MAP, _override(key, outside)])


#: Sizes and calibrations: a vanishing one divides by nothing or allocates without end.
SIZES = ["map.resolution", "map.width", "map.layer_height", "ekf.initial_position_std",
         "ekf.landmark_range_std", "ekf.compass_std_deg", "localization.sigma_hit",
         "sensors.sonar.resolution", "robot.wheel_radius", "hardware.tilt_us_per_degree",
         "simulator_config.max_step_size", "controller.update_period", "log_period"]
#: Gains, positions, times: a vanishing one is merely slow or near 0; a huge one overflows.
MAGNITUDES = ["controller.k_v", "controller.k_alpha", "navigation.k_rep", "initial_pose.x",
              "goal_pose.y", "waypoints", "simulation_duration", "map.origin_x"]


@pytest.mark.parametrize("key, value", [(k, v) for k in SIZES + MAGNITUDES
                                        for v in (1e308, -1e308)]
                         + [(k, 1e-300) for k in SIZES])
def test_magnitudes_that_would_overflow_or_vanish_are_refused(key, value):
    text = _override(key, value)
    if key == "map.origin_x":
        text = f"map: {{origin_x: {value!r}, origin_y: 0.0}}"
    elif key == "waypoints":
        key, text = "waypoints[0].x", f"waypoints: [{{x: {value!r}, y: 0, theta_deg: 0}}]"
    with pytest.raises(ScenarioError, match=rf"{re.escape(key)} must be (within|>|>=) "):
        load_scenario(scenario_text=text)


def test_a_calibration_refused_at_0_has_a_physical_minimum():
    # (tiny positive values were accepted where only 0 was refused)
    for text in ("hardware: {tilt_us_per_degree: 0.01}", "hardware: {tilt_us_per_degree: -0.01}",
                 "ekf: {camera_bearing_std_deg: 1e-9}", "localization: {particle_sigma_hit: 1e-9}",
                 "sensors: {camera: {horizontal_fov_deg: 1e-9}}"):
        with pytest.raises(ScenarioError, match="must be within"):
            load_scenario(scenario_text=text)
    assert load_scenario(scenario_text="hardware: {tilt_us_per_degree: -10}"
                         ).hardware.tilt_us_per_degree == -10


@pytest.mark.parametrize("text, message", [
    ("localization: {height_band_min: 2.0, height_band_max: 1.0}",
     "localization.height_band_min must be below localization.height_band_max"),
    ("localization: {window_min: 1.0, window_max: 0.5}", "window_min must be at most"),
    ("localization: {min_particles: 9000, max_particles: 1000}", "min_particles must be at"),
    ("scanner: {pitch_min_deg: 10, pitch_max_deg: 0}", "pitch_min_deg must be below"),
    ("map: {height_band_min: 1.2, height_band_max: 0.8}", "map.height_band_min must be below"),
    ("map: {origin_x: 1.0}", "map.origin_x and map.origin_y go together"),
    ("localization: {odometry_alphas: [0.2, 0.2]}", "odometry_alphas must be"),
    ("hardware: {lms_baud: 115200}", r"hardware.lms_baud must be one of 9600, 19200, 38400"),
    ("localization: {mode: lost}", "localization.mode must be one of tracking, global"),
])
def test_the_rules_that_relate_fields(text, message):
    with pytest.raises(ScenarioError, match=message):
        load_scenario(scenario_text=text)


def test_every_shipped_scenario_loads():
    import yaml

    names = list(yaml.safe_load(DEFAULT_SCENARIO_FILE.read_text()))
    assert len(names) >= 14
    for name in names:
        load_scenario(scenario_name=name)


def _documented_rows():
    """The bounds table docs/configuration.md holds: one row per key, from the metadata."""
    rows = []
    for key, f in _numeric_fields():
        if key in HAND_WRITTEN:
            continue
        choices = f.metadata.get("choices")
        text = (f"one of {', '.join(map(str, choices))} ({f.metadata['unit']})" if choices
                else bounds_of(f.metadata).describe())
        rows.append(f"| `{key}` | {text} |")
    for name, metadata in SIMULATOR_CONFIG_FIELDS.items():
        if "bounds" in metadata:
            rows.append(f"| `simulator_config.{name}` | {metadata['bounds'].describe()} |")
    return rows


def test_the_configuration_page_documents_every_bound():
    text = (Path(__file__).resolve().parents[2] / "docs" / "configuration.md").read_text()
    missing = [row for row in _documented_rows() if row not in text]
    assert not missing, "docs/configuration.md's bounds table wants:\n" + "\n".join(missing)


def test_navigation_scenario_loads_with_its_keys():
    s = load_scenario(scenario_name="navigate")
    assert s.navigation.enabled and s.navigation.d_0 == 0.7 and s.navigation.k_att == 10
