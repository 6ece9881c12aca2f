"""The 3D → 2D navigation map of §2.2 (fig. 4–5): frames → cloud → height band → grid.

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

Maps save and load in the ROS ``map_server`` format (PGM + YAML) and as PNG.
"""

import dataclasses as dc
import math
from pathlib import Path

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import LeafSystem

from mssr_drake.copying import CheapCopy, freeze
from mssr_drake.results import write_bytes_atomic
from mssr_drake.scenario import MapParams
from mssr_drake.systems.scanner import LaserScan, beam_rays_W, interpolate_poses
from mssr_drake.world import RobotGeometry

# ROS map_server's trinary values in the PGM.
PGM_OCCUPIED, PGM_FREE, PGM_UNKNOWN = 0, 254, 205


class MapError(ValueError):
    """A map file that cannot be read, with what and where."""


#: The most cells a grid may have (all layers together), against a typo'd size.
MAX_GRID_CELLS = 50_000_000


@dc.dataclass
class OccupancyGrid(CheapCopy):
    """Hit and free counts on a regular grid; cell (i, j) is row i (y), column j (x).

    ``origin`` is the world (x, y) of the lower-left corner of cell (0, 0);
    ``free`` has one layer per ``layer_height`` of the band [``band[0]``, ``band[1]``).
    """

    origin: np.ndarray
    resolution: float
    hits: np.ndarray      # (ny, nx) int64: in-band returns per cell
    free: np.ndarray      # (layers, ny, nx) bool: a beam crossed this layer of the cell
    hit_threshold: int = 2
    band: tuple = (0.8, 1.2)
    max_unseen_gap: float = 0.02

    @staticmethod
    def empty(origin, resolution, width, height, hit_threshold=2, *, band=(0.8, 1.2),
              layer_height=None, max_unseen_gap=None) -> "OccupancyGrid":
        nx, ny = int(math.ceil(width / resolution)), int(math.ceil(height / resolution))
        layers = 1 if layer_height is None else max(1, int(math.ceil(
            (band[1] - band[0]) / layer_height - 1e-9)))
        gap = (band[1] - band[0]) if max_unseen_gap is None else max_unseen_gap
        return OccupancyGrid(origin=np.asarray(origin, float), resolution=float(resolution),
                             hits=np.zeros((ny, nx), np.int64),
                             free=np.zeros((layers, ny, nx), bool),
                             hit_threshold=int(hit_threshold), band=tuple(band),
                             max_unseen_gap=float(gap))

    @property
    def shape(self):
        return self.hits.shape

    @property
    def layers(self) -> int:
        return self.free.shape[0]

    def copy(self) -> "OccupancyGrid":
        """A copy that can be changed (of a frozen grid too)."""
        return dc.replace(self, origin=self.origin.copy(), hits=self.hits.copy(),
                          free=self.free.copy())

    def frozen(self) -> "OccupancyGrid":
        """This grid, its arrays made read-only (copies of it share them)."""
        freeze(self.origin, self.hits, self.free)
        return self

    def occupied(self) -> np.ndarray:
        return self.hits >= self.hit_threshold

    def layer_height(self) -> float:
        return (self.band[1] - self.band[0]) / self.layers

    def known_free(self) -> np.ndarray:
        """No in-band return, and no unseen stretch of the band taller than max_unseen_gap."""
        if self.layers == 1:
            return (self.hits == 0) & self.free[0]
        allowed = int(math.floor(self.max_unseen_gap / self.layer_height() + 1e-9))
        run = np.zeros(self.shape, np.int32)
        longest = np.zeros(self.shape, np.int32)
        for layer in self.free:           # the longest run of unseen layers, per cell
            run = np.where(layer, 0, run + 1)
            np.maximum(longest, run, out=longest)
        return (self.hits == 0) & (longest <= allowed) & np.any(self.free, axis=0)

    def trinary(self) -> np.ndarray:
        """+1 occupied, 0 free, −1 unknown (ROS's occupancy values 100 / 0 / −1, scaled)."""
        out = np.full(self.shape, -1, np.int8)
        out[self.known_free()] = 0
        out[self.occupied()] = 1
        return out

    def cell_of(self, xy) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(row, column, inside) of world points (N, 2)."""
        xy = np.asarray(xy, float)
        col = np.floor((xy[..., 0] - self.origin[0]) / self.resolution).astype(np.int64)
        row = np.floor((xy[..., 1] - self.origin[1]) / self.resolution).astype(np.int64)
        inside = (row >= 0) & (row < self.shape[0]) & (col >= 0) & (col < self.shape[1])
        return row, col, inside

    def cell_centres(self):
        """(x (nx,), y (ny,)) of the cell centres."""
        ny, nx = self.shape
        return (self.origin[0] + (np.arange(nx) + 0.5) * self.resolution,
                self.origin[1] + (np.arange(ny) + 0.5) * self.resolution)

    def add_counts(self, counts: np.ndarray, xy) -> None:
        row, col, inside = self.cell_of(xy)
        flat = row[inside] * self.shape[1] + col[inside]
        np.add.at(counts.reshape(-1), flat, 1)  # O(points), not O(cells)

    def add_free(self, xy, z) -> None:
        """Marks the band layer at height z of the cell at (x, y) as seen empty."""
        row, col, inside = self.cell_of(xy)
        layer = np.clip(np.floor((np.asarray(z) - self.band[0]) / self.layer_height())
                        .astype(np.int64), 0, self.layers - 1)
        flat = (layer[inside] * self.shape[0] + row[inside]) * self.shape[1] + col[inside]
        self.free.reshape(-1)[flat] = True


def points_from_scan(scan: LaserScan, poses, geometry: RobotGeometry):
    """World points (A, 3) of a frame's returns (NaN rows for error codes), and the beam rays."""
    origins, directions = beam_rays_W(poses, scan.pitch, scan.angles, geometry)
    points = origins + directions * scan.ranges[:, None]
    return points, origins, directions


def in_band(points, params: MapParams) -> np.ndarray:
    """§2.2: height_band_min < z < height_band_max (NaN points are not)."""
    z = points[..., 2]
    with np.errstate(invalid="ignore"):
        return (z > params.height_band_min) & (z < params.height_band_max)


def band_segments(origins, directions, lengths, params: MapParams):
    """The part [t_in, t_out] of each ray, up to ``lengths``, inside the height band."""
    oz, dz = origins[:, 2], directions[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        t_lo = (params.height_band_min - oz) / dz
        t_hi = (params.height_band_max - oz) / dz
    flat = np.abs(dz) < 1e-12
    inside_flat = (oz > params.height_band_min) & (oz < params.height_band_max)
    t_in = np.where(flat, np.where(inside_flat, 0.0, np.inf), np.minimum(t_lo, t_hi))
    t_out = np.where(flat, np.where(inside_flat, np.inf, -np.inf), np.maximum(t_lo, t_hi))
    t_in = np.maximum(t_in, 0.0)
    t_out = np.minimum(t_out, lengths)
    return t_in, t_out


def clear_along(grid: OccupancyGrid, origins, directions, t_in, t_out) -> None:
    """Marks seen-empty the cells and band layers each segment crosses.

    Samples lie one cell apart horizontally and one layer apart vertically,
    whichever is closer. (A sample may step past the corner of a cell that a
    diagonal segment just grazes: that stays unknown, never wrongly free.)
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
    grid.add_free(np.column_stack([x, y]), z)


def integrate_frame(grid: OccupancyGrid, scan: LaserScan, poses, geometry: RobotGeometry,
                    params: MapParams, *, max_range: float):
    """Adds one frame to ``grid``; returns its world points (A, 3) and their in-band flags."""
    points, origins, directions = points_from_scan(scan, poses, geometry)
    band = in_band(points, params)
    grid.add_counts(grid.hits, points[band, :2])
    valid = np.isfinite(scan.ranges)
    # Stop clearing a cell short of the return, so that the hit's cell is not
    # cleared by its own beam; no echo clears the whole beam (if so set).
    end = np.where(valid, scan.ranges - grid.resolution,
                   max_range if params.clear_on_no_echo else 0.0)
    t_in, t_out = band_segments(origins, directions, end, params)
    clear_along(grid, origins, directions, t_in, t_out)
    return points, band


@dc.dataclass
class PointCloud(CheapCopy):
    """The accumulated returns: world points, their frame, pitch, band flag, reflector level."""

    points_W: np.ndarray = dc.field(default_factory=lambda: np.zeros((0, 3)))
    frame: np.ndarray = dc.field(default_factory=lambda: np.zeros(0, np.int64))
    in_band: np.ndarray = dc.field(default_factory=lambda: np.zeros(0, bool))
    reflector: np.ndarray = dc.field(default_factory=lambda: np.zeros(0, np.uint8))
    frames: int = 0

    def extended(self, points, frame, band, reflector) -> "PointCloud":
        """A new cloud with these returns added; its arrays are frozen (read-only)."""
        keep = np.all(np.isfinite(points), axis=1)
        cloud = PointCloud(points_W=np.concatenate([self.points_W, points[keep]]),
                           frame=np.concatenate([self.frame, np.full(keep.sum(), frame)]),
                           in_band=np.concatenate([self.in_band, band[keep]]),
                           reflector=np.concatenate([self.reflector, reflector[keep]]),
                           frames=self.frames + 1)
        freeze(cloud.points_W, cloud.frame, cloud.in_band, cloud.reflector)
        return cloud


@dc.dataclass
class _ProjectorState(CheapCopy):
    grid: OccupancyGrid
    cloud: PointCloud
    last_frame: int = -1
    history: list = dc.field(default_factory=list)  # [(t, pose (3,))], the last two updates


class HeightBandProjector(LeafSystem):
    """Builds the 2D navigation map from the scanner's frames (§2.2).

    .. pydrake_system::

        name: HeightBandProjector
        input_ports:
        - scan
        - pose
        output_ports:
        - occupancy_grid
        - point_cloud

    - ``scan``: the scanner's :class:`LaserScan` (abstract).
    - ``pose``: the robot's (x, y, θ) — the estimate on the robot, the truth
      or a measurement in simulation — at this system's update times; each
      beam's pose is interpolated at its own time.
    - ``occupancy_grid``: the :class:`OccupancyGrid` so far (abstract).
    - ``point_cloud``: the :class:`PointCloud` so far (abstract).

    It updates at ``period`` (the scanner's), taking in each new frame.
    """

    def __init__(self, *, geometry: RobotGeometry, params: MapParams, grid: OccupancyGrid,
                 period: float, max_range: float, offset: float = 0.0):
        LeafSystem.__init__(self)
        self.geometry, self.params, self.max_range = geometry, params, max_range
        self._scan = self.DeclareAbstractInputPort("scan", Value(LaserScan()))
        self._pose = self.DeclareVectorInputPort("pose", 3)
        # The map and the cloud are frozen: Drake's copies of the state share them, and
        # the outputs hand them out as they are (copy one to change it).
        self._state = self.DeclareAbstractState(Value(_ProjectorState(
            grid=grid.copy().frozen(), cloud=PointCloud())))
        self.DeclareAbstractOutputPort("occupancy_grid", lambda: Value(grid.copy()),
                                       self._calc_grid,
                                       prerequisites_of_calc={self.all_state_ticket()})
        self.DeclareAbstractOutputPort("point_cloud", lambda: Value(PointCloud()),
                                       self._calc_cloud,
                                       prerequisites_of_calc={self.all_state_ticket()})
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, offset, self._update)

    def _get(self, context) -> _ProjectorState:
        return context.get_abstract_state(int(self._state)).get_value()

    def _calc_grid(self, context, output):
        output.set_value(self._get(context).grid)

    def _calc_cloud(self, context, output):
        output.set_value(self._get(context).cloud)

    def _update(self, context, state):
        old = self._get(context)
        t = context.get_time()
        pose = np.array(self._pose.Eval(context))
        history = (old.history + [(t, pose)])[-3:]
        scan = self._scan.Eval(context)
        new = dc.replace(old, history=history)
        wanted = self.params.frames == "all" or scan.sweep_frame
        if scan.frame > old.last_frame and scan.frame >= 0 and wanted:
            if not np.all(np.isfinite(pose)):
                raise ValueError(f"HeightBandProjector: pose is not finite at t = {t}: {pose}")
            poses = _poses_at(history, scan.beam_times)
            grid = old.grid.copy()
            points, band = integrate_frame(grid, scan, poses, self.geometry, self.params,
                                           max_range=self.max_range)
            new = dc.replace(new, grid=grid.frozen(), last_frame=scan.frame,
                             cloud=old.cloud.extended(points, scan.frame, band, scan.reflector))
        elif scan.frame > old.last_frame:
            new = dc.replace(new, last_frame=scan.frame)
        state.get_mutable_abstract_state(int(self._state)).set_value(new)


def _poses_at(history, times):
    """Interpolated poses at ``times`` from the (t, pose) samples of ``history``."""
    ts = np.array([h[0] for h in history])
    poses = np.array([h[1] for h in history])
    if ts.size == 1:
        return np.broadcast_to(poses[0], np.shape(times) + (3,)).copy()
    k = np.clip(np.searchsorted(ts, times) - 1, 0, ts.size - 2)
    out = np.empty(np.shape(times) + (3,))
    for i in np.unique(k):
        m = k == i
        out[m] = interpolate_poses(np.asarray(times)[m], ts[i], poses[i], ts[i + 1], poses[i + 1])
    return out


# ---------------------------------------------------------------------------
# map_server files


def save_map(grid: OccupancyGrid, stem: str | Path) -> tuple[Path, Path]:
    """Writes ``stem.pgm`` and ``stem.yaml`` in ROS map_server's trinary format."""
    stem = Path(stem)
    tri = grid.trinary()
    image = np.full(tri.shape, PGM_UNKNOWN, np.uint8)
    image[tri == 0] = PGM_FREE
    image[tri == 1] = PGM_OCCUPIED
    image = image[::-1]  # PGM rows run top-down; the grid's row 0 is at the bottom
    ny, nx = image.shape
    pgm = f"P5\n# mssr-drake navigation map\n{nx} {ny}\n255\n".encode() + image.tobytes()
    pgm_path = write_bytes_atomic(stem.with_suffix(".pgm"), pgm)
    yaml_text = (f"image: {pgm_path.name}\nmode: trinary\nresolution: {grid.resolution:.6g}\n"
                 f"origin: [{grid.origin[0]:.6g}, {grid.origin[1]:.6g}, 0.0]\n"
                 "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")
    yaml_path = write_bytes_atomic(stem.with_suffix(".yaml"), yaml_text.encode())
    return pgm_path, yaml_path


def load_map(yaml_path: str | Path) -> OccupancyGrid:
    """Reads a map_server YAML + PGM back (trinary: occupied cells get hit_threshold hits)."""
    import yaml

    yaml_path = Path(yaml_path)
    try:
        meta = yaml.safe_load(yaml_path.read_text())
        image_path = yaml_path.parent / meta["image"]
        resolution = float(meta["resolution"])
        origin = np.asarray(meta["origin"][:2], float)
        negate = int(meta.get("negate", 0))
        occupied_thresh = float(meta.get("occupied_thresh", 0.65))
        free_thresh = float(meta.get("free_thresh", 0.196))
    except (OSError, KeyError, TypeError, ValueError, yaml.YAMLError) as e:
        raise MapError(f"{yaml_path}: not a map_server YAML: {e}") from None
    image = _read_pgm(image_path)[::-1].astype(float)
    p = image / 255.0 if negate else (255.0 - image) / 255.0
    grid = OccupancyGrid.empty(origin, resolution, image.shape[1] * resolution,
                               image.shape[0] * resolution)
    grid.hits[p > occupied_thresh] = grid.hit_threshold
    grid.free[:, p < free_thresh] = True
    return grid


def _read_pgm(path: Path) -> np.ndarray:
    try:
        data = Path(path).read_bytes()
    except OSError as e:
        raise MapError(f"{path}: cannot read: {e.strerror}") from None
    try:
        return _parse_pgm(data)
    except (ValueError, IndexError) as e:
        raise MapError(f"{path}: not a readable PGM: {e}") from None


def _parse_pgm(data: bytes) -> np.ndarray:
    tokens, pos = [], 0
    while len(tokens) < 4:
        if pos >= len(data):
            raise ValueError("truncated header")
        while pos < len(data) and data[pos:pos + 1].isspace():
            pos += 1
        if data[pos:pos + 1] == b"#":
            pos = data.index(b"\n", pos) + 1
            continue
        end = pos
        while end < len(data) and not data[end:end + 1].isspace():
            end += 1
        tokens.append(data[pos:end])
        pos = end
    if tokens[0] != b"P5" or int(tokens[3]) != 255:
        raise ValueError("not an 8-bit binary PGM (P5)")
    nx, ny = int(tokens[1]), int(tokens[2])
    pixels = np.frombuffer(data[pos + 1:pos + 1 + nx * ny], np.uint8)
    if pixels.size != nx * ny:
        raise ValueError(f"truncated ({pixels.size} of {nx * ny} pixels)")
    return pixels.reshape(ny, nx)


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
    from mssr_drake.plotting import plt
    from mssr_drake.results import save_figure

    ny, nx = grid.shape
    fig, ax = plt.subplots(figsize=(6.5, 6.5 * ny / max(nx, 1) + 0.5))
    draw_map(ax, grid)
    if extra is not None:
        extra(ax)
    ax.set_xlabel("X [m]")
    ax.set_ylabel("Y [m]")
    ax.set_title(title)
    return save_figure(fig, path)
