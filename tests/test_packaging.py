"""The package as it ships: its data, its version, its API, its command's output.

(CI's ``make check-wheel`` installs the built wheel, non-editable, into a fresh
environment of every CPython from 3.11 up and runs two commands from an empty folder;
these tests hold the pieces that check relies on.)
"""

import fnmatch
import io
import json
import tomllib
from importlib.metadata import version
from pathlib import Path

import numpy as np
import pytest

import mssr_drake
from mssr_drake import cli
from mssr_drake.progress import ProgressBar, show_progress
from mssr_drake.resources import MODELS_DIR, ROBOT_SDF, SCENARIOS_FILE, WORLDS_DIR

ROOT = Path(__file__).resolve().parent.parent


def test_models_are_package_data_and_every_file_ships():
    """Every file under mssr_drake/models matches a package-data glob of pyproject.toml
    (a new world is not left out of the wheel), and the checkout's models/ is that folder."""
    assert MODELS_DIR == Path(mssr_drake.__file__).resolve().parent / "models"
    assert SCENARIOS_FILE.is_file() and ROBOT_SDF.is_file() and list(WORLDS_DIR.glob("*.sdf"))
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())
    globs = config["tool"]["setuptools"]["package-data"]["mssr_drake"]
    package = MODELS_DIR.parent
    files = [p.relative_to(package).as_posix() for p in MODELS_DIR.rglob("*") if p.is_file()]
    missing = [f for f in files if not any(fnmatch.fnmatchcase(f, g) for g in globs)]
    assert not missing, f"not in the wheel's package-data: {missing}"
    assert (ROOT / "models").resolve() == MODELS_DIR.resolve()


def test_python_versions_are_not_capped():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert config["project"]["requires-python"] == ">=3.11"


def test_version_comes_from_the_metadata(capsys):
    assert mssr_drake.__version__ == version("mssr-drake")
    with pytest.raises(SystemExit) as e:
        cli.main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out.strip() == f"mssr {version('mssr-drake')}"


def test_api_names_resolve_to_their_modules():
    for name in mssr_drake._API:
        value = getattr(mssr_drake, name)
        assert value is getattr(__import__(f"mssr_drake.{mssr_drake._API[name]}",
                                           fromlist=[name]), name)
    assert set(mssr_drake._API) <= set(dir(mssr_drake))
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        mssr_drake.nothing


def test_progress_bar_into_a_file_writes_a_line_per_tenth():
    stream = io.StringIO()
    bar = ProgressBar(100, label="run", unit="s", stream=stream)
    for done in np.linspace(0, 100, 1001):
        bar.update(done)
    bar.close("ended early: goal reached")
    lines = stream.getvalue().splitlines()
    assert 10 <= len(lines) <= 12, lines
    assert lines[-1].startswith("run [========================] 100/100 s")
    assert lines[-1].endswith("ended early: goal reached") and "left" not in lines[-1]
    assert "\r" not in stream.getvalue()


def test_a_grown_total_keeps_the_log_coming():
    # a route's time limit that grows (diagram.advance's limit): the lines keep coming at
    # each tenth of the new whole way, not only at its end
    stream = io.StringIO()
    bar = ProgressBar(10, label="run", unit="s", stream=stream)
    for done in np.linspace(0, 10, 101):
        bar.update(done)
    before = len(stream.getvalue().splitlines())
    bar.set_total(100)
    for done in np.linspace(10, 60, 501):
        bar.update(done)
    lines = stream.getvalue().splitlines()[before:]
    assert len(lines) == 5, lines                            # at 20, 30, 40, 50, 60 s
    assert lines[0].startswith("run [====>") and "20/100 s" in lines[0]


def test_progress_does_not_change_a_run(capsys):
    """The bar rides on the simulator's monitor: the steps, and the log, are those of a
    plain AdvanceTo, and the termination rule still ends the run."""
    from mssr_drake.experiments.pose_control import simulate_pose_control
    from mssr_drake.scenario import load_scenario

    scenario = load_scenario(scenario_name="fig12_90")
    plain = simulate_pose_control(scenario)
    with show_progress():
        shown = simulate_pose_control(scenario, label="fig12_90")
    assert capsys.readouterr().err.splitlines()[-1].endswith("ended early: goal reached")
    assert plain.t.shape == shown.t.shape and plain.t[-1] < scenario.simulation_duration
    for name in plain.columns:
        np.testing.assert_array_equal(plain[name], shown[name])


def test_commands_print_a_short_summary_or_the_whole_json(tmp_path, capsys):
    assert cli.main(["simulate", "--out", str(tmp_path / "a")]) == 0
    captured = capsys.readouterr()
    lines = captured.out.splitlines()
    assert len(lines) == 2 and lines[0].startswith("pose control (default)")
    assert "reached the goal" in lines[0] and lines[1].startswith(f"results in {tmp_path / 'a'}")
    assert "s simulated" in captured.err                      # the progress bar
    assert cli.main(["simulate", "--out", str(tmp_path / "b"), "--json", "--quiet"]) == 0
    captured = capsys.readouterr()
    assert captured.err == ""
    assert json.loads(captured.out) == json.loads((tmp_path / "b" / "summary.json").read_text())


def test_help_names_each_command_s_own_default_scenario(capsys):
    for argv, default in ((["navigate"], "navigate"), (["montecarlo"], "montecarlo_STUDY")):
        with pytest.raises(SystemExit):
            cli.main([*argv, "--help"])
        text = " ".join(capsys.readouterr().out.split())
        assert f"the scenario to run (default: {default}" in text


def test_an_interrupted_run_restores_the_monitor_and_ends_the_bar_s_line(capsys):
    from pydrake.systems.framework import EventStatus

    from mssr_drake.diagram import advance, build_closed_loop, make_simulator
    from mssr_drake.scenario import load_scenario

    scenario = load_scenario(scenario_name="fig12_90")
    loop = build_closed_loop(scenario)
    simulator = make_simulator(scenario, loop)
    calls = []

    def note(context):
        calls.append(context.get_time())
        if len(calls) > 1:                 # (asked at each tenth of the way, into a file)
            raise KeyboardInterrupt        # as Ctrl-C would, inside the run
        return "ok"

    with show_progress(), pytest.raises(KeyboardInterrupt):
        advance(simulator, 60.0, label="run", note=note)
    err = capsys.readouterr().err
    assert err.endswith("interrupted\n")             # the bar's line ended, with why
    monitor = simulator.get_monitor()                # the termination rule, as before
    assert monitor is not None
    assert isinstance(monitor(simulator.get_context()), EventStatus)


def test_the_help_says_where_the_docs_are_and_shows_the_defaults(capsys):
    from mssr_drake.cli import main

    for argv, wanted in ((["--help"], ["docs/commands/"]),
                         (["montecarlo", "--help"], ["(default: 20,", "(default: 0)",
                                                     "(--out OUT | --resume DIR)"]),
                         (["stability", "--help"], ["(default: 1200", "(default: 0)"]),
                         (["hw", "probe", "--help"], ["(default: 10)", "[s] (default: 10)"])):
        with pytest.raises(SystemExit):
            main(argv)
        text = " ".join(capsys.readouterr().out.split())
        assert "``" not in text
        for w in wanted:
            assert w in text, (argv, w)
