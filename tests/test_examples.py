"""Every script in examples/ runs, from a folder of its own, and does what it says."""

import subprocess
import sys
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def run(name: str, *args: str, cwd: Path) -> str:
    done = subprocess.run([sys.executable, str(EXAMPLES / name), *args], cwd=cwd,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, f"{name} exited {done.returncode}:\n{done.stdout}{done.stderr}"
    return done.stdout


def test_every_example_is_tested():
    assert sorted(p.name for p in EXAMPLES.glob("*.py")) == sorted(
        ["navigate.py", "hardware_emulated.py", "analysis.py"])


def test_navigate_example_reaches_the_goal(tmp_path):
    out = run("navigate.py", cwd=tmp_path)
    assert "connected: scanner.scan," in out and "base.wheel_speed_command" in out
    assert ": at the goal, the robot at" in out


def test_navigate_example_is_about_fifteen_lines():
    code = [line for line in (EXAMPLES / "navigate.py").read_text().split('"""')[2].splitlines()
            if line.strip() and not line.startswith(("import", "from", "#"))]
    assert len(code) <= 20, code


def test_the_same_navigation_on_the_emulated_hardware(tmp_path):
    out = run("hardware_emulated.py", cwd=tmp_path)
    lines = dict(line.split(": ", 1) for line in out.splitlines())
    assert lines["simulated station"].startswith("at the goal")
    assert lines["hardware station"].startswith("at the goal")
    assert "lms_port: '/dev/pts/" in lines["the emulated devices"]


def test_analysis_example_linearizes_and_runs_a_study(tmp_path):
    out = run("analysis.py", "--runs", "4", "--workers", "2", "--out", str(tmp_path / "mc"),
              cwd=tmp_path)
    assert "Linearize at the goal, eigenvalues:" in out
    assert "4 of 4 samples ran; reached the goal: 100%" in out
    assert {p.name for p in (tmp_path / "mc").iterdir()} >= {"samples.csv", "summary.json",
                                                            "distributions.png"}


def test_the_examples_need_only_the_packages_api():
    # a script of a user's: `import mssr_drake as mssr`, and nothing from its modules
    import ast
    from pathlib import Path

    import mssr_drake

    for path in sorted((Path(__file__).resolve().parent.parent / "examples").glob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("mssr_drake"):
                raise AssertionError(f"{path.name}:{node.lineno} imports from {node.module}")
            if isinstance(node, ast.Import):
                assert not any(a.name.startswith("mssr_drake.") for a in node.names), path.name
            if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) \
                    and node.value.id == "mssr":
                assert node.attr in dir(mssr_drake), f"{path.name}: mssr.{node.attr}"


def test_a_scripts_start_and_goal_are_checked(tmp_path):
    import pytest

    import mssr_drake as mssr

    scenario = mssr.navigation_scenario(start="1,1,0", goal=(2.0, 1.0, 90))
    assert (scenario.initial_pose.x, scenario.goal_pose.theta_deg) == (1.0, 90.0)
    for bad in ("1,1", "a,b,c", (1, 2), "1,1,nan"):
        with pytest.raises(mssr.ScenarioError, match="start: expected"):
            mssr.navigation_scenario(start=bad)
    loop_type = mssr.ClosedLoop
    assert loop_type.__dataclass_fields__["loggers"].default_factory() == {}
    assert mssr.MakeClosedLoop is mssr.build_closed_loop
