"""What the figures show: the study's panels, the obstacles a map cannot hold, the
commands' short summaries of a study."""

import math

import numpy as np

from mssr_drake.analysis.montecarlo import (
    distribution_panels,
    distributions_figure,
    plot_distributions,
)
from mssr_drake.cli.montecarlo import _study_lines
from mssr_drake.plotting import draw_unmapped_obstacles, plt, primitive_z_range
from mssr_drake.raycast import BOX, CYLINDER, Primitives
from mssr_drake.world import load_world, resolve_world_path


def _records(rows):
    return [{"index": i, "seed": 10 + i, "error": None, "metrics": m} for i, m in enumerate(rows)]


def test_flags_are_rates_numbers_are_boxes_and_settings_are_left_out(tmp_path):
    records = _records([{"A": {"reached_goal": True, "collisions": 0, "noise_level": 0.1,
                               "path_ratio": math.nan, "series": [1.0, 2.0]},
                         "B": {"reached_goal": False, "collisions": 2, "noise_level": 0.2,
                               "path_ratio": math.nan}}] * 3)
    records.append({"index": 3, "seed": 13, "error": "ValueError: boom", "metrics": None})
    panels = {m: (kind, values) for m, kind, values in
              distribution_panels(records, settings=("noise_level",))}
    # A flag that is always true in one configuration and always false in the other is
    # the result that matters: a rate, not a setting.
    assert panels["reached_goal"] == ("rate", {"A": [True] * 3, "B": [False] * 3})
    assert panels["collisions"] == ("box", {"A": [0] * 3, "B": [2] * 3})
    assert "noise_level" not in panels          # declared a setting
    assert "path_ratio" not in panels           # no finite value anywhere
    assert "series" not in panels               # a list, not a number
    assert plot_distributions(records, tmp_path / "d.png", title="t").read_bytes()[:4] == \
        b"\x89PNG"
    # every panel, bars and boxes alike, labelled by the configurations (boxplot resets the
    # ticks it is given before it: the box panels said 1, 2)
    fig = distributions_figure(records, title="t", settings=("noise_level",))
    shown = [ax for ax in fig.axes if ax.get_visible()]
    assert len(shown) == 2
    for ax in shown:
        assert [t.get_text() for t in ax.get_xticklabels()] == ["A", "B"], ax.get_title()
    plt.close(fig)
    failed = [{"index": 0, "seed": 1, "error": "x", "metrics": None}]
    assert distribution_panels(failed) == []
    assert plot_distributions(failed, tmp_path / "f.png", title="t").is_file()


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


def test_obstacles_below_or_above_the_band_are_drawn_as_not_in_the_map():
    fig, ax = plt.subplots()
    world = load_world(resolve_world_path("arch_corridor_obstacle"))
    assert draw_unmapped_obstacles(ax, world, (0.8, 1.2)) == 1          # the crate
    labels = [p.get_label() for p in ax.patches]
    assert "below the band (under 0.8 m): not in the map" in labels
    world = load_world(resolve_world_path("arch_corridor"))
    assert draw_unmapped_obstacles(ax, world, (0.3, 0.5)) >= 1          # the crossbar
    assert any(label.startswith("above the band") for label in
               (p.get_label() for p in ax.patches))
    plt.close(fig)


def test_a_primitive_s_height_takes_in_its_rotation():
    about_x = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], float)     # 90° about x
    prims = Primitives(kind=[BOX, CYLINDER], R_WG=[about_x, about_x],
                       p_WG=[[0, 0, 1.0], [0, 0, 0.5]], half=[[0.1, 0.6, 0.1], [0.2, 0.2, 1.0]])
    np.testing.assert_allclose(primitive_z_range(prims, 0), (0.4, 1.6))   # its y now up
    np.testing.assert_allclose(primitive_z_range(prims, 1), (0.3, 0.7), atol=1e-9)   # lying


def test_a_wall_one_cell_thick_shows_on_a_map_of_more_cells_than_pixels():
    from mssr_drake.messages import OccupancyGrid
    from mssr_drake.plotting import draw_map, map_image

    tri = np.zeros((1200, 1000), np.int8)          # free, a wall one cell thick across it
    tri[601, :] = 1
    tri[:, :10] = -1                                # and an unknown strip
    image = map_image(tri, 4)
    assert image.shape == (300, 250)
    assert np.all(image[150, 3:] == 0.0)           # the wall, in every column it crosses
    assert np.all(image[:, :2] == 0.8) and np.all(image[:, 3:][image[:, 3:] != 0.0] == 1.0)
    np.testing.assert_array_equal(map_image(tri[:8, 10:18]), np.ones((8, 8)))
    # drawn: a block of cells to a pixel, the wall still black
    grid = OccupancyGrid.empty((0.0, 0.0), 0.05, 50.0, 60.0)      # 1000 × 1200 cells
    fig, ax = plt.subplots(figsize=(5, 5))
    try:
        draw_map(ax, grid, legend_entries=False)
        assert ax.images[0].get_array().shape[0] <= 600     # 2 × 2 cells a pixel, or more
    finally:
        plt.close(fig)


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
