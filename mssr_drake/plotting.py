"""Matplotlib for headless PNG output, and the drawings the experiments share: a pose, the
navigation map."""

import math
import sys
from pathlib import Path

import numpy as np

from mssr_drake.messages import OccupancyGrid
from mssr_drake.results import FIGURE_DPI, save_figure


class _Pyplot:
    """``matplotlib.pyplot``, imported at its first use: the processes that import the
    experiments and draw nothing (a study's workers, a live run) do not pay its 0.4 s. Its
    backend is the headless Agg where pyplot was not imported yet; a script that imported
    pyplot first keeps its own (the figures here are saved and closed, never shown)."""

    def __getattr__(self, name):
        pyplot = self.__dict__.get("pyplot")
        if pyplot is None:                 # (the first use)
            import matplotlib

            if "matplotlib.pyplot" not in sys.modules:
                matplotlib.use("Agg")
            import matplotlib.pyplot as pyplot

            self.__dict__["pyplot"] = pyplot
        return getattr(pyplot, name)


plt = _Pyplot()

__all__ = ["plt", "draw_pose", "draw_map", "draw_unmapped_obstacles", "save_map_png", "MAP_STATES",
           "LegendOnce", "primitive_footprint", "primitive_z_range"]


def draw_pose(ax, x, y, theta, *, length=0.25, color="k", label=None):
    """An arrow at (x, y) pointing along θ."""
    tip = (x + length * np.cos(theta), y + length * np.sin(theta))
    ax.plot([x, tip[0]], [y, tip[1]], color=color, lw=0.01)  # so the limits take the arrow in
    ax.annotate("", xy=tip, xytext=(x, y), arrowprops=dict(arrowstyle="->", color=color, lw=1.5))
    ax.plot([x], [y], "o", color=color, ms=4, label=label)


#: The map's three cell states as figures draw them (the grey scale of map_server's PGM).
MAP_STATES = (("occupied", 0.0), ("free", 1.0), ("unknown", 0.8))


def map_image(tri: np.ndarray, block: int = 1) -> np.ndarray:
    """The grey levels of a trinary map (1 occupied, 0 free, −1 unknown), ``block`` × ``block``
    cells to a pixel: occupied where any cell of the block is, else free where any is, else
    unknown — so that a wall one cell thick still shows on a map of more cells than pixels
    (sampled, it fell between them)."""
    tri = np.asarray(tri)
    if block > 1:
        ny, nx = tri.shape
        padded = np.full((-(-ny // block) * block, -(-nx // block) * block), -1, tri.dtype)
        padded[:ny, :nx] = tri
        tiles = padded.reshape(padded.shape[0] // block, block, padded.shape[1] // block, block)
        occupied, free = (tiles == 1).any(axis=(1, 3)), (tiles == 0).any(axis=(1, 3))
        tri = np.where(occupied, 1, np.where(free, 0, -1))
    image = np.full(tri.shape, dict(MAP_STATES)["unknown"])
    image[tri == 0] = dict(MAP_STATES)["free"]
    image[tri == 1] = dict(MAP_STATES)["occupied"]
    return image


def draw_map(ax, grid: OccupancyGrid, *, legend_entries: bool = True) -> None:
    """The map on ``ax``: occupied black, free white, unknown grey, in world metres; with
    ``legend_entries``, one entry per state for the axes' legend. A map of more cells than the
    axes have pixels is drawn a block of cells to a pixel (:func:`map_image`)."""
    tri = grid.trinary()
    ny, nx = tri.shape
    width, height = ax.figure.get_size_inches()
    box = ax.get_position()
    # pixels per cell with the map fitted to the axes at equal aspect: fewer than one, and
    # every pixel stands for a block of cells (rounded up, so that no block is dropped)
    scale = min(width * box.width / nx, height * box.height / ny) * FIGURE_DPI
    block = max(1, math.ceil(1.0 / scale - 1e-9)) if scale > 0 else 1
    image = map_image(tri, block)
    # (the padded blocks may reach past the map's last cell)
    extent = [grid.origin[0], grid.origin[0] + image.shape[1] * block * grid.resolution,
              grid.origin[1], grid.origin[1] + image.shape[0] * block * grid.resolution]
    ax.imshow(image, origin="lower", extent=extent, cmap="gray", vmin=0, vmax=1,
              interpolation="nearest")
    if legend_entries:
        for name, level in MAP_STATES:
            ax.fill([], [], fc=str(level), ec="0.4", lw=0.5, label=f"map: {name}")


class LegendOnce:
    """Labels each kind of thing once: ``label("reflector")`` is the label the first time,
    None after (matplotlib then leaves the artist out of the legend)."""

    def __init__(self):
        self.seen = set()

    def __call__(self, label: str):
        if label in self.seen:
            return None
        self.seen.add(label)
        return label


def _outline_W(prims, b) -> np.ndarray:
    """Points (N, 3) that bound primitive ``b`` in the world: a box's corners, a cylinder's
    two end circles (sampled), a sphere's bounding box."""
    from mssr_drake.raycast import CYLINDER

    if prims.kind[b] == CYLINDER:
        r, half_length = prims.half[b, 0], prims.half[b, 2]
        a = np.linspace(0, 2 * np.pi, 24, endpoint=False)
        ring = np.column_stack([r * np.cos(a), r * np.sin(a), np.zeros_like(a)])
        local = np.vstack([ring + [0, 0, half_length], ring - [0, 0, half_length]])
        return prims.p_WG[b] + local @ prims.R_WG[b].T
    return prims.corners_W[b]       # (a sphere's: its local bounding box, r in every axis)


def primitive_z_range(prims, b) -> tuple[float, float]:
    """The primitive's lowest and highest point in the world [m], whatever its rotation."""
    from mssr_drake.raycast import SPHERE

    if prims.kind[b] == SPHERE:
        return prims.p_WG[b, 2] - prims.half[b, 0], prims.p_WG[b, 2] + prims.half[b, 0]
    z = _outline_W(prims, b)[:, 2]
    return float(z.min()), float(z.max())


def _convex_hull(points: np.ndarray) -> np.ndarray:
    """The convex hull of 2D points, counter-clockwise (Andrew's monotone chain)."""
    pts = sorted(set(map(tuple, np.round(points, 9))))
    if len(pts) <= 2:
        return np.asarray(pts)

    def turn(o, a, b):                 # > 0: o -> a -> b turns left
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    def half(sequence):
        chain = []
        for p in sequence:
            while len(chain) >= 2 and turn(chain[-2], chain[-1], p) <= 0:
                chain.pop()
            chain.append(p)
        return chain[:-1]

    return np.asarray(half(pts) + half(reversed(pts)))


def primitive_footprint(prims, b, **style):
    """The primitive seen from above as a matplotlib patch (``style``: its colours, label):
    a circle for a sphere or an upright cylinder, else the hull of its outline."""
    from matplotlib.patches import Circle, Polygon

    from mssr_drake.raycast import CYLINDER, SPHERE

    upright = prims.kind[b] == CYLINDER and abs(prims.R_WG[b][2, 2]) > 0.999
    if prims.kind[b] == SPHERE or upright:
        return Circle(prims.p_WG[b, :2], prims.half[b, 0], **style)
    return Polygon(_convex_hull(_outline_W(prims, b)[:, :2]), closed=True, **style)


def draw_unmapped_obstacles(ax, world, band) -> int:
    """The world's obstacles that a map of the height band ``band`` = (low, high) cannot
    hold, hatched and labelled: those wholly below it (a crate the laser sees, the map
    does not) and those wholly above it. Returns how many were drawn."""
    from mssr_drake.raycast import BOX, CYLINDER, SPHERE

    prims, drawn, label = world.primitives, 0, LegendOnce()
    for b in range(len(prims)):
        if prims.kind[b] not in (BOX, CYLINDER, SPHERE):
            continue
        bottom, top = primitive_z_range(prims, b)
        if top < 0.02:                  # the floor
            continue
        if top < band[0]:
            where, color = f"below the band (under {band[0]:g} m): not in the map", "tab:red"
        elif bottom > band[1]:
            where, color = f"above the band (over {band[1]:g} m): not in the map", "tab:purple"
        else:
            continue
        ax.add_patch(primitive_footprint(prims, b, fc="none", ec=color, hatch="////", lw=1.0,
                                         label=label(where)))
        drawn += 1
    return drawn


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
    ax.legend(fontsize=8, loc="upper right")
    return save_figure(fig, path)
