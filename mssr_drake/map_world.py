"""A ROS ``map_server`` map (a YAML and its image) made into a world: ``mssr world from-map``.

The map is read as map_server reads it (:func:`mssr_drake.maps.read_ros_map`). Its occupied
cells (and the unknown ones, with ``unknown="occupied"``) become boxes ``wall_height`` tall
on a floor: runs of cells along rows, stacked where consecutive rows hold the same run (or
the same along columns, whichever makes fewer) — every cell covered once, no cell added
(:func:`occupied_rectangles`).
"""

import math
import time
from pathlib import Path

import numpy as np

from mssr_drake.maps import FREE, OCCUPIED, UNKNOWN, MapError, RosMap, read_ros_map


def _runs(row: np.ndarray):
    """(start, end) of each run of True in a 1D bool array, end exclusive."""
    edges = np.flatnonzero(np.diff(np.r_[False, row, False].astype(np.int8)))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist()))


def _row_rectangles(mask: np.ndarray) -> list[tuple[int, int, int, int]]:
    """Runs along each row, a run stacked onto the one above it when the same columns."""
    done, open_ = [], {}                     # (c0, c1) -> first row
    for r in range(mask.shape[0]):
        runs = set(_runs(mask[r])) if mask[r].any() else set()
        for run in list(open_):
            if run not in runs:
                done.append((open_.pop(run), run[0], r, run[1]))
        for run in runs:
            open_.setdefault(run, r)
    done += [(r0, c0, mask.shape[0], c1) for (c0, c1), r0 in open_.items()]
    return done


def occupied_rectangles(mask) -> np.ndarray:
    """Rectangles (k, 4) of (row0, col0, row1, col1), ends exclusive, that cover the True
    cells of ``mask`` exactly once each and nothing else: runs along rows merged down the
    rows, or along columns merged across them, whichever makes fewer."""
    mask = np.asarray(mask, bool)
    by_rows = _row_rectangles(mask)
    by_cols = [(r0, c0, r1, c1) for c0, r0, c1, r1 in _row_rectangles(mask.T)]
    best = min(by_rows, by_cols, key=len)
    return np.array(sorted(best), dtype=np.int64).reshape(-1, 4)


def stale_walls(walls, free, resolution: float, share: float, rng: np.random.Generator):
    """The building as it is now, where the map was drawn before: ``share`` of the map's boxes
    of 0.1 m² or more (:func:`occupied_rectangles` of ``walls``: its walls and furniture)
    changed — a piece 1–2 m long gone from a wall (a box 1 m long or more, or thin: a wall the
    map drew that is not there), a compact box (furniture, a column) moved 0.5–1.5 m into free
    space (or gone, where it fits nowhere) — and a quarter as many new boxes of 0.4–0.9 m
    (furniture the map never saw) on free cells. Returns (walls now, {"removed": k, "moved": k,
    "gone": k, "added": k})."""
    walls = np.asarray(walls, bool)
    free = np.asarray(free, bool)
    rects = occupied_rectangles(walls)
    # (a SLAM map's lone speckles are no furniture: boxes under 0.1 m² are left as they are)
    rects = rects[(rects[:, 2] - rects[:, 0]) * (rects[:, 3] - rects[:, 1])
                  * resolution ** 2 >= 0.1]
    out = walls.copy()
    counts = {"removed": 0, "moved": 0, "gone": 0, "added": 0}
    n = int(round(share * len(rects)))
    cells = lambda metres: max(1, int(round(metres / resolution)))      # noqa: E731
    rows, cols = walls.shape
    for k in rng.choice(len(rects), size=min(n, len(rects)), replace=False):
        r0, c0, r1, c1 = (int(v) for v in rects[k])
        h, w = r1 - r0, c1 - c0
        if max(h, w) * resolution >= 1.0 or max(h, w) > 3 * min(h, w):
            # a wall (long, or thin): a piece of it gone
            piece = cells(rng.uniform(1.0, 2.0))
            if h >= w:
                a = int(rng.integers(r0, max(r0 + 1, r1 - piece)))
                out[a:a + piece, c0:c1] = False
            else:
                a = int(rng.integers(c0, max(c0 + 1, c1 - piece)))
                out[r0:r1, a:a + piece] = False
            counts["removed"] += 1
            continue
        out[r0:r1, c0:c1] = False
        for _ in range(20):                                  # furniture: moved
            angle, reach = rng.uniform(0, 2 * math.pi), rng.uniform(0.5, 1.5)
            a0 = r0 + int(round(reach * math.sin(angle) / resolution))
            b0 = c0 + int(round(reach * math.cos(angle) / resolution))
            if 0 <= a0 and a0 + h <= rows and 0 <= b0 and b0 + w <= cols \
                    and free[a0:a0 + h, b0:b0 + w].all() and not out[a0:a0 + h, b0:b0 + w].any():
                out[a0:a0 + h, b0:b0 + w] = True
                counts["moved"] += 1
                break
        else:
            counts["gone"] += 1
    spots = np.argwhere(free & ~out)
    for _ in range(max(1, n // 4) if n else 0):               # new things on the floor
        side = cells(rng.uniform(0.4, 0.9))
        r, c = spots[int(rng.integers(len(spots)))]
        if r + side <= rows and c + side <= cols and free[r:r + side, c:c + side].all():
            out[r:r + side, c:c + side] = True
            counts["added"] += 1
    return out, counts


def _box_xml(name: str, centre, size, yaw: float, rgba: str) -> str:
    pose = f"{centre[0]:.6g} {centre[1]:.6g} {centre[2]:.6g} 0 0 {yaw:.9g}"
    geometry = f"<geometry><box><size>{size[0]:.6g} {size[1]:.6g} {size[2]:.6g}</size></box>" \
               "</geometry>"
    return (f'      <collision name="{name}"><pose>{pose}</pose>{geometry}</collision>\n'
            f'      <visual name="{name}"><pose>{pose}</pose>{geometry}'
            f"<material><diffuse>{rgba}</diffuse></material></visual>\n")


def world_sdf(ros_map: RosMap, rects, *, wall_height: float, name: str) -> str:
    """The SDF of the map's boxes on a floor the size of the map (a box, 0.1 m thick:
    Drake 1.51.1's SceneGraph crashes on a plane beside many boxes); ``name``: the world's,
    letters, digits and underscores (it goes into an XML comment too)."""
    res, yaw = ros_map.resolution, ros_map.origin[2]
    w, h = ros_map.size_m
    floor_centre = ros_map.to_world(np.array([w / 2, h / 2]))
    lines = ['<?xml version="1.0"?>',
             f"<!-- Made by mssr world from-map from {name}: {len(rects)} boxes "
             f"over {int(np.sum((rects[:, 2] - rects[:, 0]) * (rects[:, 3] - rects[:, 1])))} "
             f"cells at {res:g} m. -->",
             '<sdf version="1.9">', f'  <world name="{name}">',
             '    <model name="floor">', "      <static>true</static>",
             '      <link name="floor">',
             _box_xml("floor", (*floor_centre, -0.05), (w, h, 0.1), yaw, "0.55 0.45 0.35 1")
             .rstrip("\n"),
             "      </link>", "    </model>",
             '    <model name="walls">', "      <static>true</static>",
             '      <link name="walls">']
    centres = ros_map.to_world(np.column_stack([(rects[:, 1] + rects[:, 3]) * res / 2,
                                                (rects[:, 0] + rects[:, 2]) * res / 2]))
    for k, (r0, c0, r1, c1) in enumerate(rects.tolist()):
        lines.append(_box_xml(f"wall_{k}", (*centres[k], wall_height / 2),
                          ((c1 - c0) * res, (r1 - r0) * res, wall_height), yaw,
                          "0.85 0.85 0.8 1").rstrip("\n"))
    lines += ["      </link>", "    </model>", "  </world>", "</sdf>", ""]
    return "\n".join(lines)


def plot_world(ros_map: RosMap, rects, path) -> Path:
    """``world.png``: :func:`world_figure`, saved to ``path``."""
    from mssr_drake.results import save_figure

    return save_figure(world_figure(ros_map, rects), path)


def world_figure(ros_map: RosMap, rects):
    """The map's cells, the boxes outlined over them — in world metres (the map's origin and
    yaw applied), as ``--start`` and ``--goal`` take them."""
    from matplotlib import transforms
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Rectangle

    from mssr_drake.plotting import plt

    res = ros_map.resolution
    w, h = ros_map.size_m
    x0, y0, yaw = ros_map.origin
    shade = np.select([ros_map.cells == OCCUPIED, ros_map.cells == FREE], [0.0, 1.0], 0.8)
    fig, ax = plt.subplots(figsize=(8, 8 * h / w if w >= h else 8))
    to_world = transforms.Affine2D().rotate(yaw).translate(x0, y0) + ax.transData
    image = ax.imshow(shade, cmap="gray", vmin=0, vmax=1, origin="lower", extent=(0, w, 0, h),
                      interpolation="nearest")
    image.set_transform(to_world)
    boxes = [Rectangle((c0 * res, r0 * res), (c1 - c0) * res, (r1 - r0) * res)
             for r0, c0, r1, c1 in rects.tolist()]
    ax.add_collection(PatchCollection(boxes, facecolor="none", edgecolor="tab:red",
                                      linewidth=0.6, transform=to_world))
    corners = ros_map.to_world(np.array([[0, 0], [w, 0], [0, h], [w, h]], float))
    ax.set_xlim(corners[:, 0].min(), corners[:, 0].max())
    ax.set_ylim(corners[:, 1].min(), corners[:, 1].max())
    ax.set_xlabel("X [m] (the world's, as --start and --goal take it)")
    ax.set_ylabel("Y [m]")
    ax.set_title(f"{ros_map.path.name}: {len(rects)} boxes (red) over the occupied cells "
                 f"(black); unknown grey")
    ax.set_aspect("equal")
    return fig


def world_from_map(yaml_path, out, *, wall_height: float = 2.0,
                   unknown: str = "free", changes: float = 0.0, seed: int = 0) -> dict:
    """Writes ``out/world.sdf``, ``out/world.png`` and ``out/summary.json`` for a
    map_server map (see the module docstring); returns the summary. With ``changes`` > 0,
    the world is the building as it is now, ``changes`` of the map's boxes changed
    (:func:`stale_walls`, drawn from ``seed``): the map, as drawn before, is stale."""
    from mssr_drake.results import write_bytes_atomic, write_json

    if unknown not in ("free", "occupied"):
        raise MapError(f"unknown cells are 'free' or 'occupied', not {unknown!r}")
    if not (math.isfinite(wall_height) and 0.0 < wall_height <= 100.0):
        raise MapError(f"the wall height must be within 0 … 100 m, not {wall_height:g}")
    if not (math.isfinite(changes) and 0.0 <= changes <= 1.0):
        raise MapError(f"the share of the map's boxes changed must be within 0 … 1, "
                       f"not {changes:g}")
    start = time.perf_counter()
    ros_map = read_ros_map(yaml_path)
    walls = ros_map.cells == OCCUPIED
    if unknown == "occupied":
        walls |= ros_map.cells == UNKNOWN
    if not walls.any():
        walls_of = "occupied or unknown" if unknown == "occupied" else "occupied"
        raise MapError(f"{ros_map.path}: an empty map: no {walls_of} cell to make a wall of")
    changed = None
    if changes > 0:
        walls, changed = stale_walls(walls, ros_map.cells == FREE, ros_map.resolution, changes,
                                     np.random.default_rng(seed))
    rects = occupied_rectangles(walls)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    name = "".join(ch if ch.isalnum() else "_" for ch in ros_map.path.stem) or "map"
    sdf = write_bytes_atomic(out / "world.sdf", world_sdf(
        ros_map, rects, wall_height=wall_height, name=name).encode())
    plot_world(ros_map, rects, out / "world.png")
    corners = ros_map.world_corners()
    summary = {
        "command": "world from-map", "map": str(ros_map.path), "image": str(ros_map.image),
        "mode": ros_map.mode, "negate": ros_map.negate,
        "thresholds": {"occupied": ros_map.occupied_thresh, "free": ros_map.free_thresh},
        "resolution_m": ros_map.resolution, "origin": list(ros_map.origin),
        "cells": {"rows": int(walls.shape[0]), "cols": int(walls.shape[1]),
                  "occupied": int(np.sum(ros_map.cells == OCCUPIED)),
                  "free": int(np.sum(ros_map.cells == FREE)),
                  "unknown": int(np.sum(ros_map.cells == UNKNOWN)),
                  "walls": int(walls.sum())},
        "unknown_cells_are": unknown, "wall_height_m": wall_height, "boxes": int(len(rects)),
        "bounds": {"x": [float(corners[:, 0].min()), float(corners[:, 0].max())],
                   "y": [float(corners[:, 1].min()), float(corners[:, 1].max())]},
        "world": str(sdf), "seconds": time.perf_counter() - start}
    if changed is not None:
        summary["changes"] = {"share": changes, "seed": seed, **changed}
    write_json(out / "summary.json", summary)
    return summary


__all__ = ["occupied_rectangles", "plot_world", "world_from_map", "world_sdf"]


def sample_floor_plan(width_m: float = 30.0, height_m: float = 50.0, resolution: float = 0.05,
                      rng=None, *, speckle: int = 40):
    """A synthetic building as a SLAM map's image (8-bit grey, rows top-down: 0 occupied,
    254 free, 205 unknown) for tests, benchmarks and docs: 0.2 m outer walls round
    ``width_m`` × ``height_m``, a 2 m corridor along its length, rooms of 4–7 m on both
    sides behind 0.15 m walls, each with a 0.9 m door onto the corridor, a desk or a column
    in some, ``speckle`` lone occupied cells (a SLAM map's noise) in the free space, and
    unknown beyond the walls' outside half a metre."""
    rng = np.random.default_rng(0) if rng is None else rng
    margin = 0.5
    cols, rows = (int(round((v + 2 * margin) / resolution)) for v in (width_m, height_m))
    image = np.full((rows, cols), 205, np.uint8)

    def cells(v):
        return int(round(v / resolution))

    def fill(x0, y0, x1, y1, value):         # metres from the building's lower-left corner
        r0, r1 = rows - cells(y1 + margin), rows - cells(y0 + margin)
        c0, c1 = cells(x0 + margin), cells(x1 + margin)
        image[max(r0, 0):max(r1, 0), max(c0, 0):max(c1, 0)] = value

    fill(0, 0, width_m, height_m, 0)                          # the outer walls' outside
    fill(0.2, 0.2, width_m - 0.2, height_m - 0.2, 254)
    corridor = (width_m / 2 - 1.0, width_m / 2 + 1.0)
    for side, (x0, x1) in (("west", (0.2, corridor[0])), ("east", (corridor[1], width_m - 0.2))):
        wall_x = x1 if side == "west" else x0
        fill(wall_x - 0.075, 0.2, wall_x + 0.075, height_m - 0.2, 0)
        y = 0.2
        while y < height_m - 0.2 - 1.0:
            top = min(y + rng.uniform(4.0, 7.0), height_m - 0.2)
            if height_m - 0.2 - top < 3.0:
                top = height_m - 0.2
            if top < height_m - 0.2:
                fill(x0, top - 0.075, x1, top + 0.075, 0)     # the wall to the next room
            door = rng.uniform(y + 0.5, top - 1.4)
            fill(wall_x - 0.1, door, wall_x + 0.1, door + 0.9, 254)
            kind = rng.integers(3)
            cx, cy = (x0 + x1) / 2 + rng.uniform(-1, 1), (y + top) / 2 + rng.uniform(-1, 1)
            if kind == 0:                                       # a desk
                fill(cx - 0.8, cy - 0.4, cx + 0.8, cy + 0.4, 0)
            elif kind == 1:                                     # a column
                fill(cx - 0.2, cy - 0.2, cx + 0.2, cy + 0.2, 0)
            y = top
    free = np.argwhere(image == 254)
    for r, c in free[rng.choice(len(free), size=min(speckle, len(free)), replace=False)]:
        image[r, c] = 0
    return image
