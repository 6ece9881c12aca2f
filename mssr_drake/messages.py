"""The messages the diagram's systems exchange: what flows on its abstract ports, and the
named fields of its status vectors.

Both halves use these: the simulated and the hardware scanner both send a
:class:`LaserScan`, the sensors a :class:`Measurement`; the navigation stages pass
each other an :class:`OccupancyGrid`, a :class:`PointCloud` and a
:class:`PlannerState`. A message is never changed once made — its arrays are frozen
(read-only), and Drake's copies of a system's state share them; a scan and a
reading are frozen dataclasses whose copies are themselves (:mod:`mssr_drake.copying`).

The status outputs are plain vectors (so they log and plot as any signal); their
fields are named by the ``NamedTuple`` of each — ``ControllerStatus(*vector)`` reads
one, ``ControllerStatus(*log.T)`` a logged series, column by column — and
``len(ControllerStatus._fields)`` is the port's size.
"""

import dataclasses as dc
import math
from typing import NamedTuple

import numpy as np

from mssr_drake.copying import CheapCopy, Shared, copy_value, freeze

# ---------------------------------------------------------------------------
# Sensor messages


@dc.dataclass(frozen=True)
class LaserScan(Shared):
    """One frame of the LMS as the navigation sees it (sensor values only, no world pose).

    ``words`` are the B0 values the device sends; ``ranges`` [m] are NaN for
    error codes; ``reflector`` the flag bits; every beam has its own time and
    the mount's pitch at that time.
    """

    frame: int = -1
    time: float = float("nan")
    sweep_frame: bool = False          # part of a 3D sweep (not a fixed-pitch frame)
    angles: np.ndarray = dc.field(default_factory=lambda: np.zeros(0))
    beam_times: np.ndarray = dc.field(default_factory=lambda: np.zeros(0))
    pitch: np.ndarray = dc.field(default_factory=lambda: np.zeros(0))
    words: np.ndarray = dc.field(default_factory=lambda: np.zeros(0, np.uint16))
    ranges: np.ndarray = dc.field(default_factory=lambda: np.zeros(0))
    reflector: np.ndarray = dc.field(default_factory=lambda: np.zeros(0, np.uint8))

    def __post_init__(self):
        # A frame is never changed once made (a frozen dataclass, its arrays frozen): Drake's
        # copies of the scanner's state are the frame itself.
        freeze(*(a for a in (self.angles, self.beam_times, self.pitch, self.words, self.ranges,
                             self.reflector) if isinstance(a, np.ndarray)))


@dc.dataclass(frozen=True)
class Measurement(Shared):
    """The latest reading of a sensor: ``values`` (k, m), one row per item seen.

    ``ids`` tell which landmark (camera: its colour signature) a row is, −1
    where the sensor does not know. ``seq`` counts readings (−1: none yet).
    """

    seq: int = -1
    time: float = float("nan")
    values: np.ndarray = dc.field(default_factory=lambda: np.zeros((0, 1)))
    ids: np.ndarray = dc.field(default_factory=lambda: np.zeros(0, np.int64))
    source_frame: int = -1   # the scanner frame it came from (laser landmarks)
    # When each row was measured (default: ``time``): a laser landmark's beams
    # were measured up to a frame's duration before the frame was complete.
    times: np.ndarray | None = None
    # Each row's standard deviations (k, m), where the sensor knows them (a laser
    # landmark: how well its beams placed the post); None: the filter's own figures.
    stds: np.ndarray | None = None

    def __post_init__(self):
        # A reading is never changed once made (a frozen dataclass, its arrays frozen):
        # Drake's copies of a sensor's state are the reading itself.
        freeze(*(a for a in (self.values, self.ids, self.times, self.stds)
                 if isinstance(a, np.ndarray)))

    def row_times(self) -> np.ndarray:
        return np.full(len(self.values), self.time) if self.times is None else self.times


@dc.dataclass(frozen=True)
class PoseMeasurement(Shared):
    """A pose of the robot's base measured on the known map (the localizer's scan match), or
    the pose the localizer found globally (a relocalization): ``pose`` (x, y, θ) at ``time``,
    its ``covariance`` (3, 3), and how a systematic range error b of the laser moves it
    (``range_bias_sensitivity``: the pose measured is the true one + b · it). ``score``: the
    fraction of the frame's points within 2σ of the map's obstacles; ``points``: how many
    were matched. ``seq`` counts them (−1: none yet)."""

    seq: int = -1
    time: float = float("nan")
    pose: np.ndarray = dc.field(default_factory=lambda: np.full(3, np.nan))
    covariance: np.ndarray = dc.field(default_factory=lambda: np.full((3, 3), np.nan))
    range_bias_sensitivity: np.ndarray = dc.field(default_factory=lambda: np.zeros(3))
    score: float = float("nan")
    points: int = 0
    source_frame: int = -1

    def __post_init__(self):
        freeze(self.pose, self.covariance, self.range_bias_sensitivity)


# ---------------------------------------------------------------------------
# The map


#: The side of the map's tiles, in cells (see :class:`OccupancyGrid`).
TILE = 64


def freeze_array(a: np.ndarray) -> np.ndarray:
    freeze(a)
    return a


def _earliest(times: np.ndarray) -> float:
    """The earliest of ``times`` (NaN: no time), inf where there is none. (``fmin`` passes
    NaN by, as ``nanmin`` does, at a tenth of its cost.)"""
    if not len(times):
        return math.inf
    earliest = float(np.fmin.reduce(times, axis=None))
    return math.inf if math.isnan(earliest) else earliest


@dc.dataclass
class OccupancyGrid(CheapCopy):
    """Hit and free counts on a regular grid; cell (i, j) is row i (y), column j (x).

    ``origin`` is the world (x, y) of the lower-left corner of cell (0, 0);
    ``free`` has one layer per ``layer_height`` of the band [``band[0]``, ``band[1]``).

    The counts are kept in tiles of :data:`TILE` × :data:`TILE` cells, made where something
    is first recorded: the map of a building takes memory where the robot has looked, not
    over the world's bounds. A frozen grid's tiles are frozen; a :meth:`copy` shares them,
    and a write copies only the tiles it changes (a laser frame's few, not the whole map).
    ``hits`` and ``free`` are the whole grid's arrays, assembled (read-only) when read.
    """

    origin: np.ndarray
    resolution: float
    shape: tuple                 # (ny, nx)
    layers: int = 1
    hit_threshold: int = 2
    band: tuple = (0.8, 1.2)
    max_unseen_gap: float = 0.02
    # Whether a cell's returns are forgotten as beams pass through it at their heights
    # again (what moved away, a person: MapParams.clear_moved).
    clear_moved: bool = False
    # With clear_moved: returns that beams have passed by since (their cell crossed in the
    # band at any height) and that have not come again for this long [s] are forgotten too
    # (0: never; MapParams.moved_decay).
    moved_decay: float = 0.0
    # (tile row, tile column) -> in-band returns per cell (int32, TILE × TILE) / the band
    # layers a beam crossed (bool, layers × TILE × TILE) / with clear_moved, the cell's
    # returns per band layer they came from (uint16, layers × TILE × TILE)
    hit_tiles: dict = dc.field(default_factory=dict)
    free_tiles: dict = dc.field(default_factory=dict)
    return_tiles: dict = dc.field(default_factory=dict)
    # with moved_decay: the time of each cell's last return (float64, TILE × TILE), and
    # whether a beam crossed the cell since (bool, TILE × TILE)
    last_return_tiles: dict = dc.field(default_factory=dict)
    crossed_tiles: dict = dc.field(default_factory=dict)
    is_frozen: bool = False
    _dense: dict = dc.field(default_factory=dict, repr=False, compare=False)
    # tile key -> its occupied cells' count, kept over copies while the tile is unchanged
    _occupied_counts: dict = dc.field(default_factory=dict, repr=False, compare=False)
    # with moved_decay: tile key -> a time no later than its crossed cells' last returns
    # (:meth:`forget_stale` passes it by until moved_decay after it)
    _stale_from: dict = dc.field(default_factory=dict, repr=False, compare=False)

    @staticmethod
    def empty(origin, resolution, width, height, hit_threshold=2, *, band=(0.8, 1.2),
              layer_height=None, max_unseen_gap=None, clear_moved=False,
              moved_decay=0.0) -> "OccupancyGrid":
        nx, ny = int(math.ceil(width / resolution)), int(math.ceil(height / resolution))
        layers = 1 if layer_height is None else max(1, int(math.ceil(
            (band[1] - band[0]) / layer_height - 1e-9)))
        gap = (band[1] - band[0]) if max_unseen_gap is None else max_unseen_gap
        return OccupancyGrid(origin=np.asarray(origin, float), resolution=float(resolution),
                             shape=(ny, nx), layers=layers, hit_threshold=int(hit_threshold),
                             band=tuple(band), max_unseen_gap=float(gap),
                             clear_moved=bool(clear_moved), moved_decay=float(moved_decay))

    # --- whole-grid views (read-only, assembled from the tiles once per grid state)

    @property
    def hits(self) -> np.ndarray:
        """(ny, nx) int64: in-band returns per cell."""
        return self._assembled("hits", self.hit_tiles, np.int64, ())

    @property
    def free(self) -> np.ndarray:
        """(layers, ny, nx) bool: a beam crossed this layer of the cell."""
        return self._assembled("free", self.free_tiles, bool, (self.layers,))

    def _assembled(self, name, tiles, dtype, lead) -> np.ndarray:
        out = self._dense.get(name)
        if out is None:
            out = np.zeros(lead + tuple(self.shape), dtype)
            ny, nx = self.shape
            for (ti, tj), tile in tiles.items():
                r, c = ti * TILE, tj * TILE
                out[..., r:r + TILE, c:c + TILE] = tile[..., :ny - r, :nx - c]
            self._dense[name] = freeze_array(out)
        return out

    def tiles_in_use(self) -> int:
        """How many tiles hold counts (the map's memory is about that × a tile's)."""
        return len(self.hit_tiles.keys() | self.free_tiles.keys())

    # --- copies and writes

    def copy(self) -> "OccupancyGrid":
        """A grid that can be changed (of a frozen grid too); it shares the frozen tiles
        until it writes to them."""
        return dc.replace(self, origin=self.origin.copy(),
                          hit_tiles={k: copy_value(v) for k, v in self.hit_tiles.items()},
                          free_tiles={k: copy_value(v) for k, v in self.free_tiles.items()},
                          return_tiles={k: copy_value(v) for k, v in self.return_tiles.items()},
                          last_return_tiles={k: copy_value(v)
                                             for k, v in self.last_return_tiles.items()},
                          crossed_tiles={k: copy_value(v) for k, v in self.crossed_tiles.items()},
                          is_frozen=False, _dense=dict(self._dense),
                          _occupied_counts=dict(self._occupied_counts),
                          _stale_from=dict(self._stale_from))

    def frozen(self) -> "OccupancyGrid":
        """This grid, made read-only: its tiles frozen (copies of it share them), and a
        write to it raises."""
        freeze(self.origin, *self.hit_tiles.values(), *self.free_tiles.values(),
               *self.return_tiles.values(), *self.last_return_tiles.values(),
               *self.crossed_tiles.values())
        self.is_frozen = True
        return self

    def _writable(self, tiles: dict, key, make) -> np.ndarray:
        if tiles is self.hit_tiles:
            self._occupied_counts.pop(key, None)
        tile = tiles.get(key)
        if tile is None:
            tile = tiles[key] = make()
        elif not tile.flags.writeable:
            tile = tiles[key] = tile.copy()
        return tile

    def _start_write(self) -> None:
        """Before a write: refused on a frozen grid; the assembled views are stale after."""
        if self.is_frozen:
            raise ValueError("OccupancyGrid: this grid is frozen (shared); copy() it first")
        self._dense.clear()

    def _groups(self, row, col, layer=None):
        """(tile key, local rows, local columns, layers) of the cells (row, col) — and
        ``layer``, where given — tile by tile."""
        if not len(row):
            return
        self._start_write()
        ti, tj = row // TILE, col // TILE
        key = ti * (self.shape[1] // TILE + 1) + tj
        # (as 16-bit keys where the tiles are that few: numpy's stable sort of them is a
        # radix sort, 25× its sort of 64-bit ones; the same order)
        order = np.argsort(key.astype(np.uint16) if self._tile_count() <= 1 << 16 else key,
                           kind="stable")
        bounds = np.flatnonzero(np.diff(key[order])) + 1
        for group in np.split(order, bounds):
            k = group[0]
            yield ((int(ti[k]), int(tj[k])), row[group] - ti[k] * TILE, col[group] - tj[k] * TILE,
                   None if layer is None else layer[group])

    def _tile_count(self) -> int:
        """How many tile keys :meth:`_groups` may make."""
        return (self.shape[0] // TILE + 1) * (self.shape[1] // TILE + 1)

    def _cells_marked(self, xy) -> np.ndarray:
        """(ny · nx,) bool: the grid's cells that hold one of the points ``xy`` (n, 2), by
        flat index (row · nx + column): a look-up for many samples' cells at once (a sort of
        both, ``np.isin``, took 1 ms a frame)."""
        row, col, inside = self.cell_of(xy)
        marked = np.zeros(self.shape[0] * self.shape[1], bool)
        marked[row[inside] * self.shape[1] + col[inside]] = True
        return marked

    def add_hits(self, xy, z=None, *, t=None) -> None:
        """Counts one in-band return in the cell of each point (x, y), at height ``z`` (n,)
        where given. (With ``clear_moved``, each cell's returns are also counted per band
        layer they came from, for :meth:`add_free` to forget; returns without ``z`` are
        never forgotten. With ``moved_decay``, ``t`` [s] is the returns' time, for
        :meth:`forget_stale`.)"""
        row, col, inside = self.cell_of(xy)
        layer = None if z is None or not self.clear_moved else self._layer_of(z)[inside]
        shape = (self.layers, TILE, TILE)
        for key, r, c, k in self._groups(row[inside], col[inside], layer):
            tile = self._writable(self.hit_tiles, key, lambda: np.zeros((TILE, TILE), np.int32))
            np.add.at(tile, (r, c), 1)  # O(points), not O(cells)
            if k is not None:
                marks = self._writable(self.return_tiles, key,
                                       lambda: np.zeros(shape, np.uint16))
                np.add.at(marks, (k, r, c), 1)
                if self.moved_decay > 0 and t is not None:
                    self._writable(self.last_return_tiles, key,
                                   lambda: np.full((TILE, TILE), np.nan))[r, c] = t
                    self._writable(self.crossed_tiles, key,
                                   lambda: np.zeros((TILE, TILE), bool))[r, c] = False

    def add_free(self, xy, z, *, returns=None) -> None:
        """Marks the band layer at height z of the cell at (x, y) as seen empty.

        With ``clear_moved``, what moved away is forgotten as a costmap's voxel layer
        clears it: a beam that crosses a cell empty at a band layer some of its returns came
        from takes those returns away. A wall's cell is not crossed at the height it
        returned from, a table top's layers not from under it; a person who walked away
        leaves its cells to the beams that pass at the heights it was seen at. ``returns``:
        the frame's own returns (x, y) — their cells keep what the same frame saw in them
        (a beam grazing a face before another meets it)."""
        row, col, inside = self.cell_of(xy)
        layer = self._layer_of(z)[inside]
        shape = (self.layers, TILE, TILE)
        keep = None
        if self.clear_moved and returns is not None and len(returns):
            keep = self._cells_marked(returns)
        for key, r, c, k in self._groups(row[inside], col[inside], layer):
            free = self._writable(self.free_tiles, key, lambda: np.zeros(shape, bool))
            free[k, r, c] = True
            marks = self.return_tiles.get(key)
            if not self.clear_moved or marks is None:
                continue
            # the samples in cells the frame did not return from
            fresh = (np.ones(len(r), bool) if keep is None else
                     ~keep[(key[0] * TILE + r) * self.shape[1] + key[1] * TILE + c])
            if key in self.crossed_tiles:
                self._cross(key, r[fresh], c[fresh])
            crossed = fresh & (marks[k, r, c] > 0)
            if not crossed.any():
                continue
            k, r, c = k[crossed], r[crossed], c[crossed]
            # each (layer, cell) once, however many samples crossed it
            # (in a mask of the tile's layers: np.unique's sort took 0.6 ms a frame)
            once = np.zeros(self.layers * TILE * TILE, bool)
            once[(k * TILE + r) * TILE + c] = True
            unique = np.flatnonzero(once)
            k, r, c = unique // (TILE * TILE), (unique // TILE) % TILE, unique % TILE
            marks = self._writable(self.return_tiles, key, None)
            hits = self._writable(self.hit_tiles, key, None)
            np.subtract.at(hits, (r, c), marks[k, r, c].astype(np.int32))
            np.maximum(hits, 0, out=hits)
            marks[k, r, c] = 0

    def mark_passed(self, xy, *, returns=None) -> None:
        """With ``moved_decay``: the cells at (x, y) (n, 2) that a beam passed by, at any
        height a person stands in (out of the band too), without the frame returning from
        them (``returns``: its returns' (x, y)), for :meth:`forget_stale`. A person seen at
        band heights that the beams from where the robot now stands cross below or above
        the band: it is not there, or they would have met it."""
        if not (self.clear_moved and self.moved_decay > 0) or not self.crossed_tiles:
            return
        # Each cell once, however many samples passed it (beams fan out from the scanner:
        # most samples near it share cells), in a mask of the map; the frame's returns' cells
        # taken out; then each tile that holds returns to forget and that the samples reach.
        row, col, inside = self.cell_of(xy)
        ny, nx = self.shape
        passed = np.zeros(ny * nx, bool)
        passed[row[inside] * nx + col[inside]] = True
        if returns is not None and len(returns):
            kr, kc, kin = self.cell_of(returns)
            passed[kr[kin] * nx + kc[kin]] = False
        wide = nx // TILE + 1
        reached = np.zeros((ny // TILE + 1) * wide, bool)
        reached[(row[inside] // TILE) * wide + col[inside] // TILE] = True
        passed = passed.reshape(ny, nx)
        for key in [key for key in self.crossed_tiles if reached[key[0] * wide + key[1]]]:
            r0, c0 = key[0] * TILE, key[1] * TILE
            r, c = np.nonzero(passed[r0:r0 + TILE, c0:c0 + TILE])
            if len(r):
                self._start_write()
                self._cross(key, r, c)

    def _cross(self, key, r, c) -> None:
        """Tile ``key``'s cells (r, c) crossed by a beam since their last return: stale
        moved_decay after their last return."""
        self._writable(self.crossed_tiles, key, None)[r, c] = True
        self._stale_from[key] = min(self._stale_from.get(key, math.inf),
                                    _earliest(self.last_return_tiles[key][r, c]))

    def forget_around(self, xy, radius: float) -> None:
        """With ``clear_moved``: forgets the returns with heights (the sensors'; a known map's
        have none) of the cells within ``radius`` [m] of (x, y) (``math.inf``: all) — Nav2's
        clearing of its costmaps, for a way it has long waited for: what blocked it, gone,
        may lie where no beam can pass it again from where the robot stands. What is still
        there is seen again."""
        if not self.clear_moved or not self.return_tiles:
            return
        cx, cy = float(xy[0]), float(xy[1])
        local = (np.arange(TILE) + 0.5) * self.resolution
        for key in list(self.return_tiles):
            ti, tj = key
            xc = self.origin[0] + tj * TILE * self.resolution + local - cx
            yc = self.origin[1] + ti * TILE * self.resolution + local - cy
            inside = yc[:, None] ** 2 + xc[None, :] ** 2 <= radius * radius
            if not self.return_tiles[key][:, inside].any():
                continue
            self._start_write()
            marks = self._writable(self.return_tiles, key, None)
            hits = self._writable(self.hit_tiles, key, None)
            hits[inside] = np.maximum(hits[inside] - marks[:, inside].sum(axis=0, dtype=np.int32),
                                      0)
            marks[:, inside] = 0
            if key in self.last_return_tiles:
                self._writable(self.last_return_tiles, key, None)[inside] = np.nan
            if key in self.crossed_tiles:
                self._writable(self.crossed_tiles, key, None)[inside] = False

    def forget_stale(self, now: float) -> None:
        """With ``clear_moved`` and ``moved_decay``: forgets the returns (those with heights,
        :meth:`add_hits`) of the cells that beams have crossed since and that had none for
        ``moved_decay`` [s] before ``now`` — a person seen at heights that the scanner cannot
        see again from where the robot now stands (a tilted scan's side beams rise less than
        its middle). A shelf or a table top that the known map does not hold, its height not
        seen again for that long, is forgotten too, and found again as the nod passes it."""
        if not (self.clear_moved and self.moved_decay > 0):
            return
        for key, crossed in list(self.crossed_tiles.items()):
            if now - self._stale_from.get(key, math.inf) < self.moved_decay:
                continue                     # (none of its cells yet: not looked at; the
                # test as the cells' own, to the bit)
            last = self.last_return_tiles[key]
            with np.errstate(invalid="ignore"):
                stale = crossed & (now - last >= self.moved_decay)
                later = last[crossed & ~stale]
            self._stale_from[key] = _earliest(later)
            if not stale.any():
                continue
            self._start_write()
            marks = self._writable(self.return_tiles, key, None)
            hits = self._writable(self.hit_tiles, key, None)
            hits[stale] = np.maximum(hits[stale] - marks[:, stale].sum(axis=0, dtype=np.int32), 0)
            marks[:, stale] = 0
            self._writable(self.last_return_tiles, key, None)[stale] = np.nan
            self._writable(self.crossed_tiles, key, None)[stale] = False

    def _layer_of(self, z) -> np.ndarray:
        return np.clip(np.floor((np.asarray(z, float) - self.band[0]) / self.layer_height())
                       .astype(np.int64), 0, self.layers - 1)

    def set_counts(self, hits=None, free=None) -> None:
        """Replaces the whole grid's hit counts (ny, nx) and/or free layers (layers, ny, nx)
        by these arrays (a map read from a file, the true obstacles)."""
        for name, dense, tiles, lead, dtype in (
                ("hits", hits, self.hit_tiles, (), np.int32),
                ("free", free, self.free_tiles, (self.layers,), bool)):
            if dense is None:
                continue
            dense = np.asarray(dense)
            if dense.shape != lead + tuple(self.shape):
                raise ValueError(f"OccupancyGrid.set_counts: {name} has shape {dense.shape}, "
                                 f"the grid {lead + tuple(self.shape)}")
            self._start_write()
            tiles.clear()
            self._occupied_counts.clear()
            ny, nx = self.shape
            for r in range(0, ny, TILE):
                for c in range(0, nx, TILE):
                    part = dense[..., r:r + TILE, c:c + TILE]
                    if part.any():
                        tile = np.zeros(lead + (TILE, TILE), dtype)
                        tile[..., :part.shape[-2], :part.shape[-1]] = part
                        tiles[(r // TILE, c // TILE)] = tile

    # --- reading

    def occupied(self) -> np.ndarray:
        """(ny, nx) bool, read-only: at least ``hit_threshold`` in-band returns."""
        out = self._dense.get("occupied")
        if out is None:
            out = self._dense["occupied"] = freeze_array(self.hits >= self.hit_threshold)
        return out

    def occupied_near(self, xy, radius: float) -> np.ndarray:
        """The centres (n, 2) [m] of the occupied cells whose centres lie within ``radius``
        [m] of (x, y): read from the tiles there (not the whole map)."""
        x, y = float(xy[0]), float(xy[1])
        r0, c0, _ = self.cell_of(np.array([x - radius, y - radius]))
        r1, c1, _ = self.cell_of(np.array([x + radius, y + radius]))
        r0, c0 = max(int(r0), 0), max(int(c0), 0)
        r1, c1 = min(int(r1), self.shape[0] - 1), min(int(c1), self.shape[1] - 1)
        found = []
        for ti in range(r0 // TILE, r1 // TILE + 1) if r0 <= r1 else ():
            for tj in range(c0 // TILE, c1 // TILE + 1) if c0 <= c1 else ():
                tile = self.hit_tiles.get((ti, tj))
                if tile is None:
                    continue
                rows, cols = np.nonzero(tile >= self.hit_threshold)
                rows, cols = rows + ti * TILE, cols + tj * TILE
                found.append(np.column_stack([
                    self.origin[0] + (cols + 0.5) * self.resolution,
                    self.origin[1] + (rows + 0.5) * self.resolution]))
        if not found:
            return np.zeros((0, 2))
        centres = np.concatenate(found)
        return centres[np.hypot(centres[:, 0] - x, centres[:, 1] - y) <= radius]

    def occupied_count(self) -> int:
        """How many cells :meth:`occupied` holds, counted per tile and kept for the tiles a
        write did not change (a frame changes a few tiles of a building's map)."""
        total = 0
        for key, tile in self.hit_tiles.items():
            n = self._occupied_counts.get(key)
            if n is None:
                n = self._occupied_counts[key] = int(np.count_nonzero(
                    tile >= self.hit_threshold))
            total += n
        return total

    def layer_height(self) -> float:
        return (self.band[1] - self.band[0]) / self.layers

    def known_free(self) -> np.ndarray:
        """No in-band return, and no unseen stretch of the band taller than max_unseen_gap."""
        if self.layers == 1:
            return (self.hits == 0) & self.free[0]
        return (self.hits == 0) & self._seen_through(self.free) & np.any(self.free, axis=0)

    def _seen_through(self, free) -> np.ndarray:
        """Per cell of ``free`` (layers, …): no unseen stretch of its band taller than
        max_unseen_gap (the longest run of unseen layers, per cell)."""
        allowed = int(math.floor(self.max_unseen_gap / self.layer_height() + 1e-9))
        run = np.zeros(free.shape[1:], np.int32)
        longest = np.zeros(free.shape[1:], np.int32)
        for layer in free:
            run = np.where(layer, 0, run + 1)
            np.maximum(longest, run, out=longest)
        return longest <= allowed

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


@dc.dataclass(frozen=True)
class PointCloud(Shared):
    """The accumulated returns: world points, their frame, pitch, band flag, reflector level.
    Never changed once made (:meth:`extended` makes the next one)."""

    points_W: np.ndarray = dc.field(default_factory=lambda: np.zeros((0, 3)))
    frame: np.ndarray = dc.field(default_factory=lambda: np.zeros(0, np.int64))
    in_band: np.ndarray = dc.field(default_factory=lambda: np.zeros(0, bool))
    reflector: np.ndarray = dc.field(default_factory=lambda: np.zeros(0, np.uint8))
    frames: int = 0

    def __post_init__(self):
        freeze(self.points_W, self.frame, self.in_band, self.reflector)

    def extended(self, points, frame, band, reflector) -> "PointCloud":
        """A new cloud with these returns added; its arrays are frozen (read-only) views of
        a buffer that grows by doubling: the newest cloud of a buffer extends it in place
        (what the older clouds see does not change), any other starts a buffer of its own —
        a run's frames cost their own points, not the whole cloud's each."""
        keep = np.all(np.isfinite(points), axis=1)
        new = (points[keep], np.full(int(keep.sum()), frame), band[keep], reflector[keep])
        n, m = len(self.frame), len(new[1])
        buffer = self.__dict__.get("_buffer")
        if buffer is None or buffer["used"] != n or len(buffer["arrays"][1]) < n + m:
            old = (self.points_W, self.frame, self.in_band, self.reflector)
            capacity = max(2 * (n + m), 1024)
            arrays = tuple(np.empty((capacity,) + a.shape[1:], a.dtype) for a in old)
            for a, b in zip(arrays, old):
                a[:n] = b
            buffer = {"arrays": arrays, "used": n}
        arrays = buffer["arrays"]
        for a, b in zip(arrays, new):
            a[n:n + m] = b
        buffer["used"] = n + m
        cloud = PointCloud(*(a[:n + m] for a in arrays), frames=self.frames + 1)
        object.__setattr__(cloud, "_buffer", buffer)
        return cloud

    def __getstate__(self):          # (a pickle holds the points, not the buffer's room)
        return {k: v for k, v in self.__dict__.items() if k != "_buffer"}


# ---------------------------------------------------------------------------
# The plan


@dc.dataclass(frozen=True)
class Plan(Shared):
    """A planned path: world (x, y) corners from the start, and the reference poses."""

    points: np.ndarray = dc.field(default_factory=lambda: np.zeros((0, 2)))
    waypoints: np.ndarray = dc.field(default_factory=lambda: np.zeros((0, 3)))
    length: float = 0.0

    def __post_init__(self):
        freeze(self.points, self.waypoints)     # (never changed once made: shared)


# Planner status codes (the first entry of ``planner_status``).
WAITING, FOLLOWING, REACHED, FAILED = 0, 1, 2, 3
STATUS_NAMES = {WAITING: "waiting for the map", FOLLOWING: "following the path",
                REACHED: "at the goal", FAILED: "no path to the goal"}


@dc.dataclass
class PlannerState(CheapCopy):
    """The global planner's state, which its ``plan`` output publishes: the status, the
    plan being followed and its reference pose, the first plan, and what it has sensed."""

    status: int = WAITING
    plan: Plan = dc.field(default_factory=Plan)
    index: int = 0                     # the current reference pose
    replans: int = 0
    reference: np.ndarray = dc.field(default_factory=lambda: np.full(3, np.nan))
    message: str = ""
    first_plan_length: float = math.nan
    first_plan_points: np.ndarray = dc.field(default_factory=lambda: np.zeros((0, 2)))
    last_replan: float = -math.inf
    stalls: int = 0        # replans on a local minimum since the last reference passed
    # turning in place to face the reference pose first (it lay behind after a plan: the
    # controller would back into it, and nothing looks behind the robot)
    turning: bool = False
    # since when the stop zone has held the robot short of its reference (NaN: it does not)
    stopped_since: float = math.nan
    map_occupied: int = -1
    # the obstacle points sensed so far, kept for the plans after: rows (x, y, time last seen)
    memory: np.ndarray = dc.field(default_factory=lambda: np.zeros((0, 3)))
    # While the localizer has no pose: how far the robot has turned in place since it began to
    # look (or last moved) [rad], its heading then, and where it moves to see more (NaN: it
    # turns) and since when; the localizer's relocalizations seen.
    localizing: bool = False
    turned: float = 0.0
    last_heading: float = math.nan
    explore: np.ndarray = dc.field(default_factory=lambda: np.full(2, np.nan))
    explore_since: float = math.nan
    relocalizations: int = 0
    no_path_since: float = math.nan     # a replan found no path since (NaN: it found one)
    # how many times the robot stood waiting for a way (a replan found none, within the
    # patience), and how long in all [s] (the current wait not yet counted)
    waits: int = 0
    waited_s: float = 0.0
    replan_due: str = ""                # why a new plan is due at the next update ("": none)
    # the map's clearings asked for (one per long wait: the projector forgets what the
    # sensors drew, the known map kept), and the wait the last one was for
    clearings: int = 0
    cleared_wait: int = 0
    # the robot's own way here: its positions, each TRAIL_STEP from the one before, the last
    # TRAIL_POINTS of them (one frozen array); where it has stood (within STAND_RADIUS) and
    # since when, and the time it had waited for blocked ways by then; where it drives back
    # to along its way to give room (NaN: it does not), and the standing it last did so
    # from (its stood_since)
    trail: np.ndarray = dc.field(default_factory=lambda: np.zeros((0, 2)))
    stood_at: np.ndarray = dc.field(default_factory=lambda: np.full(2, np.nan))
    stood_since: float = math.nan
    waited_before: float = 0.0          # waited_by(stood_since): what it waited elsewhere
    room: np.ndarray = dc.field(default_factory=lambda: np.full(2, np.nan))
    gave_room_from: float = math.nan

    @property
    def giving_room(self) -> bool:
        """Whether the robot is driving back along its way to give room (``room`` set)."""
        return bool(np.all(np.isfinite(self.room)))

    def end_wait(self, now: float) -> None:
        """Ends a wait for a blocked way, where one is on: its time goes to ``waited_s``."""
        if math.isfinite(self.no_path_since):
            self.waited_s += now - self.no_path_since
        self.no_path_since = math.nan

    def waited_by(self, now: float) -> float:
        """The time waited for blocked ways by ``now`` [s], a wait still on counted to it."""
        on = now - self.no_path_since if math.isfinite(self.no_path_since) else 0.0
        return self.waited_s + on

    def remaining_path(self, pose) -> np.ndarray:
        """The path still to drive while following: the pose, then the corners after the
        current reference's predecessor (empty otherwise)."""
        if self.status != FOLLOWING or not len(self.plan.points):
            return np.zeros((0, 2))
        return np.vstack([np.asarray(pose, float)[:2], self.plan.points[self.index + 1:]])


# ---------------------------------------------------------------------------
# Status vectors


class ControllerStatus(NamedTuple):
    """The Lyapunov controller's ``status``: the flags are 0 or 1; ``time_goal_reached`` is
    the time of the update that first found the goal reached (NaN while it is not);
    ``aligning``: turning in place onto the goal heading."""

    at_goal: float
    invalid_input: float
    time_goal_reached: float
    aligning: float


class PlannerStatus(NamedTuple):
    """The global planner's ``planner_status``: a status code (WAITING, FOLLOWING, REACHED,
    FAILED), the replans so far, the current reference pose's index and the plan's
    length [m]."""

    code: float
    replans: float
    reference_index: float
    path_length: float


class FieldStatus(NamedTuple):
    """The potential field's ``status``: active (an obstacle within d₀ in view), the body's
    distance to the nearest obstacle in view [m], local_minimum (no progress), the
    times of the last laser frame and the last sonar echo [s], when something moving
    comes within ``give_way_margin`` of the footprint if the robot stands [s] (inf: nothing
    does), and the gap [m] from the footprint's circle to a person standing ahead who was
    seen moving in the last seconds (inf: none within ``social_distance``)."""

    active: float
    distance: float
    local_minimum: float
    laser_time: float
    sonar_time: float
    approach_time: float = math.inf
    person_gap: float = math.inf


#: The localizer's states (the first entry of ``localization_status``): tracking on the map,
#: searching it globally with no pose yet, several poses fit (similar rooms, a symmetric
#: corridor), or lost (the scans stopped fitting the map where the estimate is).
TRACKING, GLOBAL, AMBIGUOUS, LOST = 0, 1, 2, 3
LOCALIZATION_NAMES = {TRACKING: "tracking", GLOBAL: "global", AMBIGUOUS: "ambiguous",
                      LOST: "lost"}


class LocalizationStatus(NamedTuple):
    """The map localizer's ``localization_status``: its state (TRACKING, GLOBAL, AMBIGUOUS,
    LOST), the last frame's match ``score`` (the fraction of its points within 2σ of the
    map's obstacles; NaN before any), the points it matched, the particles the filter holds
    (0 while tracking), the filter's modes, the weight of the heaviest, how many times the
    localizer has set the estimate (relocalizations), when it matched last [s], and while it
    searches, where its last frames show the most room (explore_x, explore_y in the estimate's
    frame; NaN: nowhere, or tracking) — where the robot may move to see more."""

    state: float
    score: float
    points: float
    particles: float
    modes: float
    best_weight: float
    relocalizations: float
    match_time: float
    explore_x: float
    explore_y: float


class SafetyStatus(NamedTuple):
    """The safety arbiter's ``safety_status``: the command's source (0 controller, 1
    potential field), stop_zone on, watchdog tripped, the free distance ahead [m], and
    giving way (standing for something moving that comes at the robot)."""

    source: float
    stop_zone: float
    watchdog: float
    free_distance: float
    give_way: float = 0.0
