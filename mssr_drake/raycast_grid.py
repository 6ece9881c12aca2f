"""The ray caster at building scale: a uniform grid over the primitives, walked ray by ray.

A world of thousands of primitives (a building from its ROS map: ``mssr world from-map``)
makes every-pair casting cost rays × primitives. Here the primitives' footprints (x, y)
are binned once into a uniform grid (:class:`PrimitiveGrid`); each ray walks the cells
its (x, y) path crosses, nearest first (Amanatides and Woo's traversal), tests each
primitive of a cell once (exactly: the same box, cylinder, sphere and half-space tests
as :mod:`mssr_drake.raycast`), and stops at the first cell that begins beyond its nearest
hit. So a ray's cost grows with what it passes, not with the size of the world.

The walk is compiled with Numba (one thread): numpy's per-call cost, paid on every cell
of every ray, would be most of the time (docs/benchmarks.md measures both against Open3D's
Embree). Results are those of :func:`mssr_drake.raycast.cast_rays`: per ray the distance
to the first hit within ``max_range`` (inf for none) and the primitive's index (−1), the
lowest index on a tie.
"""

import math

import numba
import numpy as np
from numba import njit, prange

from mssr_drake.numeric import one_signature

# (the kinds of mssr_drake.raycast, repeated: this module is imported from it)
_BOX, _CYLINDER, _SPHERE = 0, 1, 2
_T_MIN = 1e-9
#: The most cells a grid may have.
MAX_CELLS = 4_000_000
#: From this many rays on, :meth:`PrimitiveGrid.cast` walks them on every core.
PARALLEL_MIN_RAYS = 4096


class PrimitiveGrid:
    """The bounded primitives' x-y bounding boxes binned into square cells of ``cell``
    metres over their extent: ``start`` (cells + 1) and ``items`` (CSR, each cell's
    primitives in index order); ``unbounded``: the half-spaces and the primitives under a
    quarter of the world or more, tested by every ray."""

    def __init__(self, prims, cell: float | None = None):
        bounded = np.flatnonzero(prims.bounded)
        self.aligned = np.all(prims.R_WG == np.eye(3), axis=(1, 2))
        unbounded = np.flatnonzero(~prims.bounded)
        if bounded.size:
            corners = prims.corners_W[bounded]
            lo, hi = corners[:, :, :2].min(axis=1), corners[:, :, :2].max(axis=1)
            # A primitive under a quarter of the world or more (a floor, a ceiling) is
            # tested by every ray before its walk, as the half-spaces are: not in every cell.
            area = np.prod(hi.max(axis=0) - lo.min(axis=0))
            wide = np.prod(hi - lo, axis=1) >= 0.25 * area
            if wide.any() and not wide.all():
                unbounded = np.sort(np.concatenate([unbounded, bounded[wide]]))
                bounded, corners, lo, hi = bounded[~wide], corners[~wide], lo[~wide], hi[~wide]
            self.origin = lo.min(axis=0)
            extent = np.maximum(hi.max(axis=0) - self.origin, 1e-9)
            # (a ray that has risen above everything, or sunk below, meets nothing more)
            self.z_range = (float(corners[:, :, 2].min()), float(corners[:, :, 2].max()))
        else:
            lo = hi = np.zeros((0, 2))
            self.origin, extent = np.zeros(2), np.ones(2)
            self.z_range = (0.0, 0.0)
        self.unbounded = unbounded.astype(np.int64)
        if cell is None:      # half the primitives' spacing (measured best, 0.3–0.4 m
            # in a building of 2500 boxes: docs/benchmarks.md)
            cell = 0.45 * math.sqrt(extent[0] * extent[1] / max(bounded.size, 1))
            cell = min(max(cell, 0.1), 2.0)
        cell = max(cell, math.sqrt(extent[0] * extent[1] / MAX_CELLS))
        self.cell = float(cell)
        self.shape = tuple(int(v) for v in np.maximum(np.ceil(extent / cell), 1))
        nx, ny = self.shape
        i0 = np.clip(np.floor((lo - self.origin) / cell).astype(np.int64), 0, [nx - 1, ny - 1])
        i1 = np.clip(np.floor((hi - self.origin) / cell).astype(np.int64), 0, [nx - 1, ny - 1])
        spans = (i1[:, 0] - i0[:, 0] + 1) * (i1[:, 1] - i0[:, 1] + 1)
        owner = np.repeat(bounded, spans)
        cells = np.concatenate([
            (np.arange(a[1], b[1] + 1)[:, None] * nx + np.arange(a[0], b[0] + 1)[None, :]).ravel()
            for a, b in zip(i0, i1)]) if bounded.size else np.zeros(0, np.int64)
        order = np.lexsort((owner, cells))
        self.items = owner[order].astype(np.int64)
        self.start = np.searchsorted(cells[order], np.arange(nx * ny + 1)).astype(np.int64)

    def cast(self, prims, origins, directions, max_range: float, parallel: bool | None = None):
        """(ranges, hit) of unit-direction rays (N, 3); one origin (1, 3) or one per ray.
        ``parallel``: the rays walked on every core (Numba's threads); None: from
        PARALLEL_MIN_RAYS rays on, where Numba has more than one thread (a scanner's
        frame, a sonar's cone: one thread — waking the others costs more)."""
        origins = np.ascontiguousarray(np.broadcast_to(origins, directions.shape), float)
        directions = np.ascontiguousarray(directions, float)
        cast = _cast_parallel if use_threads(len(directions), parallel) else _cast
        return cast(origins, directions, float(max_range), *self.walk_args(prims))

    def walk_args(self, prims) -> tuple:
        """What the compiled walk (:func:`_walk`) takes after its rays and ``max_range``."""
        return (prims.kind, self.aligned, prims.R_WG, prims.p_WG, prims.half, self.unbounded,
                float(self.origin[0]), float(self.origin[1]), *self.z_range, self.cell,
                self.shape[0], self.shape[1], self.start, self.items)


def use_threads(rays: int, parallel: bool | None) -> bool:
    """Whether ``rays`` are walked on every core: ``parallel`` as given, or where it is
    None, from PARALLEL_MIN_RAYS rays on where Numba has more than one thread."""
    if parallel is None:
        return rays >= PARALLEL_MIN_RAYS and numba.get_num_threads() > 1
    return parallel


@njit(cache=True, error_model="numpy")
def _roots(a, b, c):
    disc = b * b - 4.0 * a * c
    if disc < 0.0 or a == 0.0:
        return math.inf, math.inf
    sq = math.sqrt(disc)
    return (-b - sq) / (2.0 * a), (-b + sq) / (2.0 * a)


@njit(cache=True, error_model="numpy")
def _nearer(best, t):
    return t if (t > _T_MIN and t < best) else best


@njit(cache=True, error_model="numpy", inline="always")
def _slab(o, d, inv, h, near, far):
    """One axis of the slab test: (near, far) narrowed to |x| <= h (``inv``: 1 / ``d``); a
    ray along the slab's planes outside it misses: (inf, -inf)."""
    if d == 0.0:
        if o < -h or o > h:
            return math.inf, -math.inf
        return near, far
    t1, t2 = (-h - o) * inv, (h - o) * inv
    return max(near, min(t1, t2)), min(far, max(t1, t2))


@njit(cache=True, error_model="numpy")
def _box(o0, o1, o2, d0, d1, d2, i0, i1, i2, h0, h1, h2):
    """The slab test of the box |x| <= h0, |y| <= h1, |z| <= h2 (``i``: 1 / ``d``)."""
    near, far = _slab(o0, d0, i0, h0, -math.inf, math.inf)
    near, far = _slab(o1, d1, i1, h1, near, far)
    near, far = _slab(o2, d2, i2, h2, near, far)
    if near <= far and far > _T_MIN:
        return near if near > _T_MIN else far
    return math.inf


@njit(cache=True, error_model="numpy")
def _local(kind, o0, o1, o2, d0, d1, d2, i0, i1, i2, h0, h1, h2):
    """The distance to a primitive of ``kind`` along a ray in its frame."""
    if kind == _BOX:
        return _box(o0, o1, o2, d0, d1, d2, i0, i1, i2, h0, h1, h2)
    if kind == _CYLINDER:
        best = math.inf
        ta, tb = _roots(d0 * d0 + d1 * d1, 2.0 * (o0 * d0 + o1 * d1), o0 * o0 + o1 * o1 - h0 * h0)
        if math.isfinite(ta) and abs(o2 + ta * d2) <= h2:
            best = _nearer(best, ta)
        if math.isfinite(tb) and abs(o2 + tb * d2) <= h2:
            best = _nearer(best, tb)
        if d2 != 0.0:
            for cap in (-h2, h2):
                tc = (cap - o2) * i2
                x, y = o0 + tc * d0, o1 + tc * d1
                if x * x + y * y <= h0 * h0:
                    best = _nearer(best, tc)
        return best
    if kind == _SPHERE:
        ta, tb = _roots(d0 * d0 + d1 * d1 + d2 * d2, 2.0 * (o0 * d0 + o1 * d1 + o2 * d2),
                        o0 * o0 + o1 * o1 + o2 * o2 - h0 * h0)
        return _nearer(_nearer(math.inf, ta), tb)
    if d2 < 0.0:                                      # the half-space z <= 0
        tz = -o2 * i2
        if tz > _T_MIN:
            return tz
    return math.inf


@njit(cache=True, error_model="numpy", inline="always")
def _intersect(b, kind, aligned, R, p, half, ox, oy, oz, dx, dy, dz, ix, iy, iz):
    """The distance along one ray to primitive ``b`` (inf for a miss) (the arrays indexed
    here, not sliced: a slice is a new array object per test); ``ix``, ``iy``, ``iz``:
    1 / the direction, used as it is for an aligned primitive (one branch per case: a
    merge of the two frames' values compiles to slow code). Inlined where it is called:
    a call passes its six arrays, and each costs a reference count taken and given back
    per test — shared between the threads of a parallel walk (the lab's sweep: 2.4 → 1.75
    ms on one thread, 1.9 → 1.3 on two)."""
    rx, ry, rz = ox - p[b, 0], oy - p[b, 1], oz - p[b, 2]
    if aligned[b]:                                    # R is the identity
        return _local(kind[b], rx, ry, rz, dx, dy, dz, ix, iy, iz, half[b, 0], half[b, 1],
                      half[b, 2])
    o0 = rx * R[b, 0, 0] + ry * R[b, 1, 0] + rz * R[b, 2, 0]
    o1 = rx * R[b, 0, 1] + ry * R[b, 1, 1] + rz * R[b, 2, 1]
    o2 = rx * R[b, 0, 2] + ry * R[b, 1, 2] + rz * R[b, 2, 2]
    d0 = dx * R[b, 0, 0] + dy * R[b, 1, 0] + dz * R[b, 2, 0]
    d1 = dx * R[b, 0, 1] + dy * R[b, 1, 1] + dz * R[b, 2, 1]
    d2 = dx * R[b, 0, 2] + dy * R[b, 1, 2] + dz * R[b, 2, 2]
    return _local(kind[b], o0, o1, o2, d0, d1, d2, 1.0 / d0, 1.0 / d1, 1.0 / d2, half[b, 0],
                  half[b, 1], half[b, 2])


@njit(cache=True, error_model="numpy")
def _walk(origins, directions, i0, i1, ranges, hit, max_range, kind, aligned, R, p, half,
          unbounded, x0, y0, z0, z1, cell, nx, ny, start, items):
    """Rays ``i0`` to ``i1`` walked, their results written into ``ranges`` and ``hit`` (the
    others left as they are)."""
    stamp = np.full(kind.shape[0], -1, np.int64)
    gx1, gy1 = x0 + nx * cell, y0 + ny * cell
    inv_cell = 1.0 / cell
    for i in range(i0, i1):
        ox, oy, oz = origins[i, 0], origins[i, 1], origins[i, 2]
        dx, dy, dz = directions[i, 0], directions[i, 1], directions[i, 2]
        inv_x, inv_y, inv_z = 1.0 / dx, 1.0 / dy, 1.0 / dz
        best, which = math.inf, -1
        for b in unbounded:
            t = _intersect(b, kind, aligned, R, p, half, ox, oy, oz, dx, dy, dz, inv_x, inv_y,
                           inv_z)
            if t <= max_range and (t < best or (t == best and b < which)):
                best, which = t, b
        # the ray's stretch inside the grid's box (products with 1 / d: no divisions)
        t_in, t_out = 0.0, min(max_range, best)
        for o, d, inv, lo, hi in ((ox, dx, inv_x, x0, gx1), (oy, dy, inv_y, y0, gy1),
                                  (oz, dz, inv_z, z0, z1)):
            if d == 0.0:
                if o < lo or o > hi:
                    t_in, t_out = 1.0, 0.0
            else:
                t1, t2 = (lo - o) * inv, (hi - o) * inv
                if t1 > t2:
                    t1, t2 = t2, t1
                t_in, t_out = max(t_in, t1), min(t_out, t2)
        if t_in <= t_out:
            ix = min(max(int(math.floor((ox + t_in * dx - x0) * inv_cell)), 0), nx - 1)
            iy = min(max(int(math.floor((oy + t_in * dy - y0) * inv_cell)), 0), ny - 1)
            step_x = 1 if dx > 0 else -1
            step_y = 1 if dy > 0 else -1
            next_x = delta_x = next_y = delta_y = math.inf
            if dx != 0.0:
                next_x = (x0 + (ix + (1 if dx > 0 else 0)) * cell - ox) * inv_x
                delta_x = cell * abs(inv_x)
            if dy != 0.0:
                next_y = (y0 + (iy + (1 if dy > 0 else 0)) * cell - oy) * inv_y
                delta_y = cell * abs(inv_y)
            while True:
                c = iy * nx + ix
                for k in range(start[c], start[c + 1]):
                    b = items[k]
                    if stamp[b] == i:
                        continue
                    stamp[b] = i
                    t = _intersect(b, kind, aligned, R, p, half, ox, oy, oz, dx, dy, dz,
                                   inv_x, inv_y, inv_z)
                    if t <= max_range and (t < best or (t == best and b < which)):
                        best, which = t, b
                        t_out = min(t_out, t)
                if min(next_x, next_y) > t_out:
                    break
                if next_x < next_y:
                    ix += step_x
                    next_x += delta_x
                    if ix < 0 or ix >= nx:
                        break
                else:
                    iy += step_y
                    next_y += delta_y
                    if iy < 0 or iy >= ny:
                        break
        ranges[i], hit[i] = (best, which) if which >= 0 else (math.inf, -1)


@njit(cache=True, error_model="numpy")
def _cast(origins, directions, max_range, kind, aligned, R, p, half, unbounded, x0, y0, z0, z1,
          cell, nx, ny, start, items):
    n = directions.shape[0]
    ranges, hit = np.empty(n), np.empty(n, np.int64)
    _walk(origins, directions, 0, n, ranges, hit, max_range, kind, aligned, R, p, half,
          unbounded, x0, y0, z0, z1, cell, nx, ny, start, items)
    return ranges, hit


#: Rays per task of the parallel walk (each task walks its rays as :func:`_cast` does, with
#: its own marks of what it tested).
PARALLEL_CHUNK = 512


@njit(cache=True, error_model="numpy", parallel=True)
def _cast_parallel(origins, directions, max_range, kind, aligned, R, p, half, unbounded, x0, y0,
                   z0, z1, cell, nx, ny, start, items):
    """:func:`_cast` on every core: the rays in chunks of PARALLEL_CHUNK, each chunk walked
    on one thread straight into the results (the same walk per ray: the same results)."""
    n = directions.shape[0]
    ranges, hit = np.empty(n), np.empty(n, np.int64)
    chunks = (n + PARALLEL_CHUNK - 1) // PARALLEL_CHUNK
    for c in prange(chunks):
        _walk(origins, directions, c * PARALLEL_CHUNK, min(n, (c + 1) * PARALLEL_CHUNK), ranges,
              hit, max_range, kind, aligned, R, p, half, unbounded, x0, y0, z0, z1, cell, nx,
              ny, start, items)
    return ranges, hit


# The laser's beams: their rays made and walked in one compiled pass. (Here, beside the
# walk: Numba's cache checks only the file of the kernel it loads, so a kernel and what it
# calls live in one file — else a change to the walk would leave a stale scanner path.)

@njit(cache=True)
def _laser_rays_span(pitch, x, y, heading, D, k, p, origins, directions, i0, i1):
    """Beams ``i0`` to ``i1`` (in row order) of the beams' world rays
    (:meth:`~mssr_drake.world.RobotGeometry.laser_rays_W_stacked`) into ``origins`` and
    ``directions`` (n, 3): beam i = (r, a) with the mount at ``pitch[r, a]``, the base at
    (``x[r, a]``, ``y[r, a]``) headed ``heading[r, a]``, its angle's terms ``D[:, :, a]``;
    ``k`` (3, 3), ``p`` = p_BP. A beam at the pitch or the heading of the one before takes
    its cosine and sine (the same values: a robot that stands still, a mount held level)."""
    if i0 >= i1:
        return                                   # (no beams: no columns either)
    columns = pitch.shape[1]
    r, a = i0 // columns, i0 % columns
    last_pitch = last_heading = math.nan
    c = s = cos_t = sin_t = 0.0
    for i in range(i0, i1):
        if pitch[r, a] != last_pitch:
            last_pitch = pitch[r, a]
            c, s = math.cos(last_pitch), math.sin(last_pitch)
        if heading[r, a] != last_heading:
            last_heading = heading[r, a]
            cos_t, sin_t = math.cos(last_heading), math.sin(last_heading)
        dx = c * D[0, 0, a] + s * D[1, 0, a] + D[2, 0, a]
        dy = c * D[0, 1, a] + s * D[1, 1, a] + D[2, 1, a]
        dz = c * D[0, 2, a] + s * D[1, 2, a] + D[2, 2, a]
        ox = p[0] + c * k[0, 0] + s * k[1, 0] + k[2, 0]
        oy = p[1] + c * k[0, 1] + s * k[1, 1] + k[2, 1]
        oz = p[2] + c * k[0, 2] + s * k[1, 2] + k[2, 2]
        origins[i, 0] = x[r, a] + cos_t * ox - sin_t * oy
        origins[i, 1] = y[r, a] + sin_t * ox + cos_t * oy
        origins[i, 2] = oz
        directions[i, 0] = cos_t * dx - sin_t * dy
        directions[i, 1] = sin_t * dx + cos_t * dy
        directions[i, 2] = dz
        a += 1
        if a == columns:
            r, a = r + 1, 0


def _read(dtype, ndim):
    """Numba's type of a read-only C-contiguous array."""
    return numba.types.Array(dtype, ndim, "C", readonly=True)


#: A beam's input (rows, columns): read-only, in any layout.
_BEAMS = numba.types.Array(numba.float64, 2, "A", readonly=True)
#: The compiled entry points' types, one signature each: the beams' four inputs (rows,
#: columns) read-only in any layout (a broadcast view or an array of their own), D (3, 3, A),
#: k (3, 3) and p_BP (3,), the rays (n, 3) written; for the casts the results (n,), the
#: range and the world's grid (:meth:`PrimitiveGrid.walk_args`),
#: read-only (a world's arrays may be frozen).
_RAYS_SIGNATURE = (_BEAMS,) * 4 + (_read(numba.float64, 3), _read(numba.float64, 2),
                                   _read(numba.float64, 1), numba.float64[:, ::1],
                                   numba.float64[:, ::1])
_CAST_SIGNATURE = _RAYS_SIGNATURE + (
    numba.float64[::1], numba.int64[::1], numba.float64, _read(numba.int64, 1),
    _read(numba.boolean, 1), _read(numba.float64, 3), _read(numba.float64, 2),
    _read(numba.float64, 2), _read(numba.int64, 1)) + (numba.float64,) * 5 + (
    numba.int64,) * 2 + (_read(numba.int64, 1),) * 2


@one_signature(numba.void(*_RAYS_SIGNATURE), cache=True)
def _laser_rays(pitch, x, y, heading, D, k, p, origins, directions):
    """The beams' world rays, all of them (:func:`_laser_rays_span`)."""
    _laser_rays_span(pitch, x, y, heading, D, k, p, origins, directions, 0, origins.shape[0])


@one_signature(numba.void(*_RAYS_SIGNATURE), cache=True, parallel=True)
def _laser_rays_parallel(pitch, x, y, heading, D, k, p, origins, directions):
    """:func:`_laser_rays` on every core, in chunks of PARALLEL_CHUNK beams."""
    n = origins.shape[0]
    chunks = (n + PARALLEL_CHUNK - 1) // PARALLEL_CHUNK
    for c in prange(chunks):
        _laser_rays_span(pitch, x, y, heading, D, k, p, origins, directions,
                         c * PARALLEL_CHUNK, min(n, (c + 1) * PARALLEL_CHUNK))


@one_signature(numba.void(*_CAST_SIGNATURE), cache=True, error_model="numpy")
def _cast_laser(pitch, x, y, heading, D, k, p, origins, directions, ranges, hit, max_range,
                kind, aligned, R, p_WG, half, unbounded, x0, y0, z0, z1, cell, nx, ny, start,
                items):
    """:meth:`~mssr_drake.world.RobotGeometry.cast_laser`: the rays made
    (:func:`_laser_rays_span`), then walked (:func:`_walk`)."""
    n = origins.shape[0]
    _laser_rays_span(pitch, x, y, heading, D, k, p, origins, directions, 0, n)
    _walk(origins, directions, 0, n, ranges, hit, max_range, kind, aligned, R, p_WG, half,
          unbounded, x0, y0, z0, z1, cell, nx, ny, start, items)


@one_signature(numba.void(*_CAST_SIGNATURE), cache=True, error_model="numpy",
               parallel=True)
def _cast_laser_parallel(pitch, x, y, heading, D, k, p, origins, directions, ranges, hit,
                         max_range, kind, aligned, R, p_WG, half, unbounded, x0, y0, z0, z1,
                         cell, nx, ny, start, items):
    """:func:`_cast_laser` on every core, in chunks of PARALLEL_CHUNK beams, each made and
    walked by one thread."""
    n = origins.shape[0]
    chunks = (n + PARALLEL_CHUNK - 1) // PARALLEL_CHUNK
    for c in prange(chunks):
        i0, i1 = c * PARALLEL_CHUNK, min(n, (c + 1) * PARALLEL_CHUNK)
        _laser_rays_span(pitch, x, y, heading, D, k, p, origins, directions, i0, i1)
        _walk(origins, directions, i0, i1, ranges, hit, max_range, kind, aligned, R, p_WG,
              half, unbounded, x0, y0, z0, z1, cell, nx, ny, start, items)


def laser_rays(pitch, x, y, heading, D, k, p, origins, directions) -> None:
    """The beams' world rays into ``origins`` and ``directions`` (:func:`_laser_rays_span`),
    on every core from PARALLEL_MIN_RAYS beams on."""
    rays = _laser_rays_parallel if use_threads(len(origins), None) else _laser_rays
    rays(pitch, x, y, heading, D, k, p, origins, directions)


def cast_laser_beams(beams: tuple, ranges, hit, max_range: float, walk: tuple) -> None:
    """The beams' rays made (``beams``: :func:`laser_rays`'s arguments) and walked through
    the grid (``walk``: :meth:`PrimitiveGrid.walk_args`) into ``ranges`` and ``hit``, in
    one pass, on every core from PARALLEL_MIN_RAYS beams on."""
    cast = _cast_laser_parallel if use_threads(len(beams[-1]), None) else _cast_laser
    cast(*beams, ranges, hit, max_range, *walk)
