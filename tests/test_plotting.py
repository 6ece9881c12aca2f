"""What the figures show: the obstacles a map cannot hold, a map of more cells than pixels."""

import numpy as np

from mssr_drake.plotting import draw_unmapped_obstacles, plt, primitive_z_range
from mssr_drake.raycast import BOX, CYLINDER, Primitives


def test_obstacles_below_or_above_the_band_are_drawn_as_not_in_the_map(shipped_world):
    fig, ax = plt.subplots()
    world = shipped_world("arch_corridor_obstacle")
    assert draw_unmapped_obstacles(ax, world, (0.8, 1.2)) == 1          # the crate
    labels = [p.get_label() for p in ax.patches]
    assert "below the band (under 0.8 m): not in the map" in labels
    world = shipped_world("arch_corridor")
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


def test_pyplot_is_imported_at_its_first_use_with_the_headless_backend():
    # (a study's workers import the experiments and draw nothing: 0.4 s of their start-up;
    # svg: a backend that matplotlib would keep, as it would not keep Tk without a display)
    import os
    import subprocess
    import sys

    code = ("import sys; import mssr_drake.experiments.studies; "
            "before = 'matplotlib.pyplot' in sys.modules; "
            "from mssr_drake.plotting import plt; fig, ax = plt.subplots(); plt.close(fig); "
            "import matplotlib; print(before, matplotlib.get_backend().lower(), "
            "plt.figure is sys.modules['matplotlib.pyplot'].figure)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={**os.environ, "MPLBACKEND": "svg"})
    assert out.stdout.split() == ["False", "agg", "True"]


def test_a_script_that_imported_pyplot_first_keeps_its_backend():
    import os
    import subprocess
    import sys

    code = ("import io, matplotlib, matplotlib.pyplot as mine; "
            "from mssr_drake.plotting import plt; fig, ax = plt.subplots(); "
            "fig.savefig(io.BytesIO(), format='png'); plt.close(fig); "
            "print(matplotlib.get_backend().lower(), plt.figure is mine.figure)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, env={**os.environ, "MPLBACKEND": "svg"})
    assert out.stdout.split() == ["svg", "True"]
