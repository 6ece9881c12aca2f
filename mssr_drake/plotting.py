"""Matplotlib for headless PNG output, and the drawings the experiments share: a pose, the
navigation map."""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from mssr_drake.messages import OccupancyGrid  # noqa: E402
from mssr_drake.results import save_figure  # noqa: E402

__all__ = ["plt", "draw_pose", "draw_map", "save_map_png"]


def draw_pose(ax, x, y, theta, *, length=0.25, color="k", label=None):
    """An arrow at (x, y) pointing along θ."""
    tip = (x + length * np.cos(theta), y + length * np.sin(theta))
    ax.plot([x, tip[0]], [y, tip[1]], color=color, lw=0.01)  # so the limits take the arrow in
    ax.annotate("", xy=tip, xytext=(x, y), arrowprops=dict(arrowstyle="->", color=color, lw=1.5))
    ax.plot([x], [y], "o", color=color, ms=4, label=label)


def draw_map(ax, grid: OccupancyGrid) -> None:
    """The map on ``ax``: occupied black, free white, unknown grey, in world metres."""
    tri = grid.trinary()
    image = np.full(tri.shape, 0.8)
    image[tri == 0] = 1.0
    image[tri == 1] = 0.0
    ny, nx = tri.shape
    extent = [grid.origin[0], grid.origin[0] + nx * grid.resolution,
              grid.origin[1], grid.origin[1] + ny * grid.resolution]
    ax.imshow(image, origin="lower", extent=extent, cmap="gray", vmin=0, vmax=1,
              interpolation="nearest")


def save_map_png(grid: OccupancyGrid, path: str | Path, *, title: str = "", extra=None) -> Path:
    """The map as a picture (:func:`draw_map`), with ``extra(ax)`` drawn over it."""
    ny, nx = grid.shape
    fig, ax = plt.subplots(figsize=(6.5, 6.5 * ny / max(nx, 1) + 0.5))
    draw_map(ax, grid)
    if extra is not None:
        extra(ax)
    ax.set_xlabel("X [m]")
    ax.set_ylabel("Y [m]")
    ax.set_title(title)
    return save_figure(fig, path)
