"""The 3D → 2D navigation map's math (§2.2, fig. 4–5): frames → cloud → height band → grid.

Each frame's returns become world points with the robot pose and the mount
pitch at each beam's own time. The points whose height lies in the band
(default 0.8 m < z < 1.2 m) are summed per cell of an occupancy grid — the
paper's "sum of the marked frames" — and a cell with at least
``hit_threshold`` of them is occupied. Every beam also clears what it
crosses while inside the band, whether or not its return lies in the band
(out-of-band returns, and beams with no echo, still prove the band empty
along their way: the classic costmap bug of dropping them is not made here).

Free space is kept per thin layer of the band (``layer_height``, default
1 cm): a beam that passes over a table top clears only the layers above the
top, one under it only those below. A cell is free only when no in-band
return fell in it and no stretch of its band taller than ``max_unseen_gap``
(default 3 cm) went unseen; so the inside of a solid thing, or a table top
in the band, is never free — it stays unknown where no beam hit it.

The grid is :class:`~mssr_drake.messages.OccupancyGrid`; it saves and loads in the
ROS ``map_server`` format through :mod:`mssr_drake.maps`.
"""

import numpy as np

from mssr_drake.lms import ABOVE_MAXIMUM, NO_ECHO, RANGE_MASK
from mssr_drake.messages import LaserScan, OccupancyGrid
from mssr_drake.scenario import MapParams
from mssr_drake.world import RobotGeometry


def points_from_scan(scan: LaserScan, poses, geometry: RobotGeometry):
    """World points (A, 3) of a frame's returns (NaN rows for error codes), and the beam rays."""
    origins, directions = geometry.laser_rays_W_stacked(np.atleast_2d(poses), scan.pitch,
                                                        scan.angles)
    points = origins + directions * scan.ranges[:, None]
    return points, origins, directions


def in_band(points, params: MapParams) -> np.ndarray:
    """§2.2: height_band_min < z < height_band_max (NaN points are not)."""
    z = points[..., 2]
    with np.errstate(invalid="ignore"):
        return (z > params.height_band_min) & (z < params.height_band_max)


#: A beam that crosses a cell's column below this height [m] (a standing person's, and
#: more) without returning from it has passed by what stood there
#: (:meth:`~mssr_drake.messages.OccupancyGrid.mark_passed`).
PASSING_HEIGHT = 2.0


def band_segments(origins, directions, lengths, params: MapParams):
    """The part [t_in, t_out] of each ray, up to ``lengths``, inside the height band."""
    return height_segments(origins, directions, lengths, params.height_band_min,
                           params.height_band_max)


def height_segments(origins, directions, lengths, low: float, high: float):
    """The part [t_in, t_out] of each ray, up to ``lengths``, between heights ``low`` and
    ``high``."""
    oz, dz = origins[:, 2], directions[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        t_lo = (low - oz) / dz
        t_hi = (high - oz) / dz
    flat = np.abs(dz) < 1e-12
    inside_flat = (oz > low) & (oz < high)
    t_in = np.where(flat, np.where(inside_flat, 0.0, np.inf), np.minimum(t_lo, t_hi))
    t_out = np.where(flat, np.where(inside_flat, np.inf, -np.inf), np.maximum(t_lo, t_hi))
    t_in = np.maximum(t_in, 0.0)
    t_out = np.minimum(t_out, lengths)
    return t_in, t_out


def clear_along(grid: OccupancyGrid, origins, directions, t_in, t_out, *,
                returns=None) -> None:
    """Marks seen-empty the cells and band layers each segment crosses.

    Samples lie one cell apart horizontally and one layer apart vertically,
    whichever is closer. (A sample may step past the corner of a cell that a
    diagonal segment just grazes: that stays unknown, never wrongly free.) ``returns``: the
    frame's in-band returns (x, y), whose cells it does not clear
    (:meth:`~mssr_drake.messages.OccupancyGrid.add_free`).
    """
    horizontal = np.hypot(directions[:, 0], directions[:, 1])
    span = np.where(t_out > t_in, t_out - t_in, 0.0)
    steps = np.maximum(span * horizontal / grid.resolution,
                       span * np.abs(directions[:, 2]) / grid.layer_height())
    n = np.where(span > 0, np.ceil(steps).astype(np.int64) + 1, 0)
    total = int(n.sum())
    if total == 0:
        return
    dt = (t_out - t_in) / np.maximum(n - 1, 1)
    k = np.arange(total) - np.repeat(np.cumsum(n) - n, n)
    t = np.repeat(t_in, n) + k * np.repeat(dt, n)
    x = np.repeat(origins[:, 0], n) + t * np.repeat(directions[:, 0], n)
    y = np.repeat(origins[:, 1], n) + t * np.repeat(directions[:, 1], n)
    z = np.repeat(origins[:, 2], n) + t * np.repeat(directions[:, 2], n)
    grid.add_free(np.column_stack([x, y]), z, returns=returns)


def horizontal_samples(origins, directions, t_in, t_out, step: float) -> np.ndarray:
    """Points (x, y) along each segment [t_in, t_out] of the rays, ``step`` [m] apart
    horizontally (its ends included)."""
    horizontal = np.hypot(directions[:, 0], directions[:, 1])
    span = np.where(t_out > t_in, t_out - t_in, 0.0)
    n = np.where(span > 0, np.ceil(span * horizontal / step).astype(np.int64) + 1, 0)
    total = int(n.sum())
    if total == 0:
        return np.zeros((0, 2))
    dt = span / np.maximum(n - 1, 1)
    k = np.arange(total) - np.repeat(np.cumsum(n) - n, n)
    t = np.repeat(t_in, n) + k * np.repeat(dt, n)
    return np.column_stack([np.repeat(origins[:, 0], n) + t * np.repeat(directions[:, 0], n),
                            np.repeat(origins[:, 1], n) + t * np.repeat(directions[:, 1], n)])


def integrate_frame(grid: OccupancyGrid, scan: LaserScan, poses, geometry: RobotGeometry,
                    params: MapParams, *, max_range: float):
    """Adds one frame to ``grid``; returns its world points (A, 3) and their in-band flags."""
    points, origins, directions = points_from_scan(scan, poses, geometry)
    band = in_band(points, params)
    grid.add_hits(points[band, :2], points[band, 2], t=float(scan.time))
    valid = np.isfinite(scan.ranges)
    # Stop clearing a cell short of the return, so that the hit's cell is not
    # cleared by its own beam; no echo (or an echo beyond the maximum) clears the whole
    # beam (if so set) — a beam without a range for another reason (dazzle, or dropped by
    # the host's check) clears nothing.
    no_echo = ~valid
    if len(scan.words) == len(scan.ranges):
        word = scan.words & RANGE_MASK
        no_echo &= (word == NO_ECHO) | (word == ABOVE_MAXIMUM)
    end = np.where(valid, scan.ranges - grid.resolution,
                   np.where(no_echo & params.clear_on_no_echo, max_range, 0.0))
    t_in, t_out = band_segments(origins, directions, end, params)
    clear_along(grid, origins, directions, t_in, t_out, returns=points[band, :2])
    if grid.clear_moved and grid.moved_decay > 0:
        t_in, t_out = height_segments(origins, directions, end, 0.0, PASSING_HEIGHT)
        returns = points[np.all(np.isfinite(points), axis=1), :2]
        grid.mark_passed(horizontal_samples(origins, directions, t_in, t_out,
                                            grid.resolution), returns=returns)
    grid.forget_stale(float(scan.time))
    return points, band
