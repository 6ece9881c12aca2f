import math

import pytest

from mssr_drake.cli import main
from mssr_drake.scenario import DEFAULT_SCENARIO_FILE, Scenario, ScenarioError, load_scenario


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
