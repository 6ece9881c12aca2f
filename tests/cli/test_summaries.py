"""The commands' short summaries of a study and of a run."""

from mssr_drake.cli.montecarlo import _study_lines


def test_the_short_summary_of_a_study_names_its_first_failure():
    summary = {"study": "ekf", "runs": 3, "succeeded": 2, "wall_time_s": 4.0,
               "backend": "local processes",
               "failures": [{"index": 2, "seed": 77, "error": "ValueError: a bad\nsample"}],
               "configs": {"A": {"x_m": {"n": 2, "mean": 1.0, "std": 0.1, "ci95": [0.9, 1.1]}}},
               "consistency": {"consistent": True, "average_nees": 3.0}}
    lines = _study_lines(summary)
    assert lines[0] == "montecarlo ekf: 2 of 3 samples ran (1 failed) in 4.0 s on local processes"
    assert lines[1] == ("  the first failure: sample 2 (seed 77): ValueError: a bad sample "
                        "(rerun it alone with --rerun 77)")
    assert lines[2] == "  A: x_m 1 [0.9, 1.1]"
    assert lines[3] == "  consistency: consistent True"


def test_the_short_summaries_count_in_words():
    from mssr_drake.cli.experiments import _navigation_line, _pose_control_line

    run = {"reached_goal": False, "time_s": 12.04, "path_length_m": 3.0, "replans": 1,
           "collisions": 1, "min_clearance_m": 0.2, "message": "no path"}
    line = _navigation_line(run)
    assert "1 replan," in line and "1 collision," in line
    assert line.startswith("did NOT reach the goal; stopped after 12.0 s")
    run.update(reached_goal=True, replans=3, collisions=0)
    line = _navigation_line(run)
    assert line.startswith("reached the goal in 12.0 s") and "3 replans, 0 collisions" in line
    missed = {"reached_goal": False, "time_to_goal_s": None, "final_position_error_m": 0.1,
              "final_heading_error_deg": 2.0, "lyapunov_nonincreasing": True}
    line = _pose_control_line(missed)
    assert line.startswith("did NOT reach the goal, final error 100.00 mm") and " -" not in line
