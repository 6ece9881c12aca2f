"""Fig. 11: the fused EKF against odometry alone, and the systematic errors it learns."""

import json

import pytest

from drawings import check_diagram_svg


@pytest.fixture(scope="module")
def fig11(experiment):
    out, code = experiment("fig11")
    assert code == 0
    return out


def test_fig11_full_fusion_beats_odometry_by_far(fig11):
    summary = json.loads((fig11 / "summary.json").read_text())
    configs = summary["configs"]
    assert set(configs) == {"odometry", "odometry+compass", "odometry+compass+lrf",
                            "odometry+compass+lrf+camera"}
    for c in configs.values():
        assert {"rmse_position_m", "rmse_heading_deg", "final_position_error_m"} <= set(c)
    odometry, full = configs["odometry"], configs["odometry+compass+lrf+camera"]
    assert odometry["rmse_position_m"] > 0.2          # the wheels' systematic errors
    assert full["rmse_position_m"] < 0.02
    assert summary["fusion_improvement_factor"] > 10
    assert full["corrections"]["laser_landmarks"]["accepted"] > 100
    assert full["corrections"]["camera"]["accepted"] > 50
    assert summary["reached_goal"]
    header = (fig11 / "log.csv").read_text().splitlines()[0].split(",")
    assert header[:4] == ["t", "x", "y", "theta"] and "odometry_x" in header
    check_diagram_svg(fig11, "ekf", "laser_landmarks")


def test_fig11_fusion_learns_the_systematic_errors(fig11):
    """The augmented state's wheel and laser errors end near the simulated ones, with a
    standard deviation well under their prior's."""
    from mssr_drake.scenario import EkfParams

    errors = json.loads((fig11 / "summary.json").read_text())["systematic_errors"]
    prior = EkfParams()
    priors = {"right_wheel_radius_error": prior.wheel_radius_error_std,
              "left_wheel_radius_error": prior.wheel_radius_error_std,
              "wheel_base_error": prior.wheel_base_error_std,
              "laser_range_bias_m": prior.laser_range_bias_std}
    for name, e in errors.items():
        assert abs(e["estimated"] - e["true"]) < 3 * e["std"], name
        assert e["std"] < priors[name] / 2, name
