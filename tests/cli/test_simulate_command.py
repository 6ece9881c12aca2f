"""mssr simulate."""

import json

from drawings import check_diagram_svg
from mssr_drake.cli import main


def test_simulate_command_on_an_override(tmp_path):
    code = main(["simulate", "--out", str(tmp_path), "--scenario-name", "fig12_30",
                 "--set", "goal_pose: {x: -1.0, y: 1.5, theta_deg: 180}"])
    assert code == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["goal"] == [-1.0, 1.5, 180.0] and summary["reached_goal"]
    check_diagram_svg(tmp_path, "dynamics", "motors")
