"""Fig. 12: the pose controller's three runs, their logs and figures."""

import csv
import json

import pytest

from drawings import check_diagram_svg


@pytest.fixture(scope="module")
def fig12(experiment):
    out, code = experiment("fig12")
    assert code == 0
    return out


def test_summary_has_the_three_runs(fig12):
    summary = json.loads((fig12 / "summary.json").read_text())
    assert [r["goal"] for r in summary["runs"]] == [[2, 2, 30], [2, 2, 60], [2, 2, 90]]
    for run in summary["runs"]:
        assert run["final_position_error_m"] < 0.01
        assert run["final_heading_error_deg"] < 1.0
        assert run["lyapunov_nonincreasing"] is True
        assert 5 < run["time_to_goal_s"] < 60
        assert run["max_abs_v_mps"] <= 0.5 + 1e-12
        assert run["max_abs_omega_radps"] <= 1.5 + 1e-12
    assert summary["all_reached_goal"] is True


def test_logs_and_figures(fig12):
    for name in ("fig12_30", "fig12_60", "fig12_90"):
        with open(fig12 / "runs" / name / "log.csv") as f:
            rows = list(csv.reader(f))
        assert rows[0][:6] == ["t", "x", "y", "theta", "v", "omega"]
        last = [float(v) for v in rows[-1][:4]]
        assert abs(last[1] - 2) < 0.01 and abs(last[2] - 2) < 0.01
    for png in ("fig12.png", "trajectories.png", "linear_velocity.png", "angular_velocity.png"):
        data = (fig12 / png).read_bytes()
        assert data.startswith(b"\x89PNG") and len(data) > 10_000
    for folder in (fig12, *(fig12 / "runs" / n for n in ("fig12_30", "fig12_60", "fig12_90"))):
        check_diagram_svg(folder)
