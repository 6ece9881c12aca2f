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
