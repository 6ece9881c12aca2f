"""Vectorised ray casting against boxes, cylinders, spheres and half-spaces.

The primitives come from the SceneGraph (:mod:`mssr_drake.world` reads the
inspector's shapes and poses); nothing here knows about SDF. Two entry points:

- :func:`cast_rays`: any rays; each walks a uniform grid over the primitives
  (:mod:`mssr_drake.raycast_grid`, compiled), testing only what it passes — in a building
  of thousands as in a room of eight (the walk is 4–90× the dense cast's speed there
  too, with the same results); ``dense=True`` casts every ray against every primitive
  (chunked numpy), the reference the walk is tested against.
- :func:`cast_fans`: rays in planar fans from one origin each — a laser
  scanner's frames. A broad phase culls, per (frame, primitive), the beams
  that cannot reach the primitive: a convex primitive meets the fan's plane
  only if its corners lie on both sides of it, and the beams that can hit it
  lie within the angles of its corners projected onto the plane. Only the
  surviving (beam, primitive) pairs get the exact test.

Both return, per ray, the distance to the first hit (``inf`` where nothing is
hit within ``max_range``) and the index of the primitive hit (−1 for none).
"""

import dataclasses as dc
import math

import numpy as np

BOX, CYLINDER, SPHERE, HALFSPACE = 0, 1, 2, 3
KIND_NAMES = {BOX: "Box", CYLINDER: "Cylinder", SPHERE: "Sphere", HALFSPACE: "HalfSpace"}

# Hits closer than this to the ray's origin are ignored (a ray leaving a surface).
_T_MIN = 1e-9

# The unit cube's corners, scaled by a primitive's half extents.
_CUBE = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)


@dc.dataclass
class Primitives:
    """A set of primitives as arrays (struct of arrays), all in the world frame W.

    ``R_WG`` (B, 3, 3) and ``p_WG`` (B, 3) are each geometry's pose; ``half``
    (B, 3) its half extents in its own frame: a box's half sizes, a cylinder's
    (r, r, length/2) about its z axis, a sphere's (r, r, r); unused for a
    half-space, whose outward normal is its frame's +z through ``p_WG``.
    """

    kind: np.ndarray
    R_WG: np.ndarray
    p_WG: np.ndarray
    half: np.ndarray

    def __post_init__(self):
        # (contiguous: the compiled walk takes them so)
        self.kind = np.ascontiguousarray(np.asarray(self.kind, dtype=np.int64).reshape(-1))
        n = self.kind.size
        self.R_WG = np.ascontiguousarray(np.asarray(self.R_WG, dtype=float).reshape(n, 3, 3))
        self.p_WG = np.ascontiguousarray(np.asarray(self.p_WG, dtype=float).reshape(n, 3))
        self.half = np.ascontiguousarray(np.asarray(self.half, dtype=float).reshape(n, 3))
        # World-frame corners of each primitive's local bounding box (B, 8, 3).
        self.corners_W = self.p_WG[:, None, :] + np.einsum(
            "bij,bkj->bki", self.R_WG, _CUBE[None, :, :] * self.half[:, None, :])
        self.bounded = self.kind != HALFSPACE
        self.bounding_radius = np.linalg.norm(self.half, axis=1)
        # Per kind, in the order of the kinds: (kind, indices of that kind, and for the
        # dense cast their R_WG (g, 3, 3), R_WG's columns side by side (3, 3g), p_WG
        # (g, 1, 3) and half extents (3, g, 1)).
        self.kind_groups = []
        for k in np.unique(self.kind):
            index = np.flatnonzero(self.kind == k)
            R = self.R_WG[index]
            self.kind_groups.append((int(k), index, R, R.transpose(1, 0, 2).reshape(3, -1),
                                     self.p_WG[index][:, None, :],
                                     np.ascontiguousarray(self.half[index].T[:, :, None])))

        self._grid = None

    def __len__(self):
        return int(self.kind.size)

    def grid(self):
        """The :class:`~mssr_drake.raycast_grid.PrimitiveGrid` over these primitives, built
        on first use (a world's primitives do not change)."""
        if self._grid is None:
            from mssr_drake.raycast_grid import PrimitiveGrid

            self._grid = PrimitiveGrid(self)
        return self._grid



def intersect_pairs(prims: Primitives, origins, directions, index):
    """Distance along each ray to primitive ``index`` of it (inf for a miss).

    ``origins``, ``directions`` (M, 3) and ``index`` (M,) are one pair per
    row; directions need not be unit (the distance is in their units).
    """
    origins = np.asarray(origins, float)
    directions = np.asarray(directions, float)
    index = np.asarray(index, np.int64)
    t = np.full(index.shape, np.inf)
    if index.size == 0:
        return t
    R = prims.R_WG[index]
    # Into the geometry frame: o_G = R_WGᵀ (o − p), d_G = R_WGᵀ d.
    o = np.matmul((origins - prims.p_WG[index])[:, None, :], R)[:, 0]
    d = np.matmul(directions[:, None, :], R)[:, 0]
    half = prims.half[index]
    kind = prims.kind[index]
    for k in np.unique(kind):
        m = kind == k
        t[m] = _intersect_one(k, tuple(o[m].T), tuple(d[m].T), tuple(half[m].T))
    return t


# The kernels take the rays' origins and directions in the primitive's frame
# as component tuples (x, y, z) of arrays that broadcast against each other,
# so that a fan's per-frame origin is never expanded to every beam.


def _box(o, d, half):
    """The box |x| ≤ hx, |y| ≤ hy, |z| ≤ hz (slab test)."""
    near = far = None
    for k in range(3):
        inv = 1.0 / d[k]
        t1 = (-half[k] - o[k]) * inv
        t2 = (half[k] - o[k]) * inv
        lo, hi = np.fmin(t1, t2), np.fmax(t1, t2)  # fmin/fmax drop the NaN of 0·inf
        near = lo if near is None else np.fmax(near, lo)
        far = hi if far is None else np.fmin(far, hi)
    hit = (near <= far) & (far > _T_MIN)
    return np.where(hit, np.where(near > _T_MIN, near, far), np.inf)


def _box_stacked(o, d, half):
    """:func:`_box` with the three axes stacked first: o, d, half (3, …)."""
    inv = 1.0 / d
    t1 = (-half - o) * inv
    t2 = (half - o) * inv
    near = np.fmin(t1, t2).max(axis=0)    # fmin/fmax drop the NaN of 0·inf
    far = np.fmax(t1, t2).min(axis=0)
    hit = (near <= far) & (far > _T_MIN)
    return np.where(hit, np.where(near > _T_MIN, near, far), np.inf)


def _quadratic_roots(a, b, c):
    disc = b * b - 4 * a * c
    sq = np.sqrt(np.where(disc >= 0, disc, np.nan))
    return (-b - sq) / (2 * a), (-b + sq) / (2 * a)


def _first_positive(*candidates):
    best = np.full(np.broadcast(*candidates).shape, np.inf)
    for c in candidates:
        best = np.where((c > _T_MIN) & (c < best), c, best)
    return best


def _cylinder(o, d, radius, half_length):
    """The cylinder about z, |z| ≤ half_length, x² + y² ≤ radius²."""
    a = d[0] * d[0] + d[1] * d[1]
    b = 2 * (o[0] * d[0] + o[1] * d[1])
    c = o[0] * o[0] + o[1] * o[1] - radius * radius
    candidates = []
    for ts in _quadratic_roots(a, b, c):
        z = o[2] + ts * d[2]
        candidates.append(np.where(np.abs(z) <= half_length, ts, np.inf))
    for cap in (-half_length, half_length):
        tc = (cap - o[2]) / d[2]
        x = o[0] + tc * d[0]
        y = o[1] + tc * d[1]
        candidates.append(np.where(x * x + y * y <= radius * radius, tc, np.inf))
    return _first_positive(*candidates)


def _sphere(o, d, radius):
    a = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
    b = 2 * (o[0] * d[0] + o[1] * d[1] + o[2] * d[2])
    c = o[0] * o[0] + o[1] * o[1] + o[2] * o[2] - radius * radius
    return _first_positive(*_quadratic_roots(a, b, c))


def _halfspace(o, d):
    """The half-space z ≤ 0; a ray going down meets z = 0."""
    tz = -o[2] / d[2]
    return np.where((d[2] < 0) & (tz > _T_MIN), tz, np.inf)


def _to_geometry_frame(R, v):
    """v_G = R_WGᵀ v_W for component arrays; a turn about z alone (most of a world's
    furniture) costs half the general product."""
    if R[2, 2] == 1.0:
        c, s = R[0, 0], R[1, 0]
        return (c * v[0] + s * v[1], c * v[1] - s * v[0], v[2])
    return tuple(v[0] * R[0, k] + v[1] * R[1, k] + v[2] * R[2, k] for k in range(3))


def _components(v, F, A):
    """(x, y, z) arrays, each (F, A), from an (F, A, 3) array or a tuple of three."""
    if isinstance(v, tuple):
        return tuple(np.asarray(c, float).reshape(F, A) for c in v)
    v = np.asarray(v, float).reshape(F, A, 3)
    return tuple(np.ascontiguousarray(v[..., k]) for k in range(3))


def _intersect_one(kind, o, d, half):
    """Distances along rays (o, d) — component tuples in the primitive's frame — to it."""
    with np.errstate(divide="ignore", invalid="ignore"):
        if kind == BOX:
            return _box(o, d, half)
        if kind == CYLINDER:
            return _cylinder(o, d, half[0], half[2])
        if kind == SPHERE:
            return _sphere(o, d, half[0])
        return _halfspace(o, d)


def _reduce_first_hit(ray_id, t, prim_index, n_rays, max_range):
    """Per ray, the smallest t (≤ max_range) over its pairs, and which primitive."""
    ranges = np.full(n_rays, np.inf)
    hit = np.full(n_rays, -1, dtype=np.int64)
    keep = np.isfinite(t) & (t <= max_range)
    if not np.any(keep):
        return ranges, hit
    ray_id, t, prim_index = ray_id[keep], t[keep], prim_index[keep]
    order = np.lexsort((t, ray_id))
    ray_sorted = ray_id[order]
    first = np.ones(order.size, dtype=bool)
    first[1:] = ray_sorted[1:] != ray_sorted[:-1]
    winners = order[first]
    ranges[ray_id[winners]] = t[winners]
    hit[ray_id[winners]] = prim_index[winners]
    return ranges, hit


def cast_rays(prims: Primitives, origins, directions, *, max_range=np.inf, chunk=200_000,
              dense=False, parallel=None):
    """Casts unit-direction rays against the primitives; returns (range, hit index): per
    ray the distance to the first hit within ``max_range`` (inf for none) and the
    primitive's index (−1), the lowest index on a tie.

    Each ray walks the primitives' grid (:meth:`Primitives.grid`, built on first use), on
    every core for a large batch (``parallel``: as
    :meth:`~mssr_drake.raycast_grid.PrimitiveGrid.cast` takes it).
    ``dense``: per kind of primitive, the rays are brought into every primitive's frame
    at once, (primitives × rays) arrays with no gathers, in chunks of about ``chunk``
    pairs; a ray's first hit is the smallest distance over them."""
    origins = np.atleast_2d(np.asarray(origins, float))
    directions = np.atleast_2d(np.asarray(directions, float))
    one_origin = origins.shape[0] == 1
    n, b = directions.shape[0], len(prims)
    if not one_origin and origins.shape != directions.shape:
        origins = np.broadcast_to(origins, directions.shape)
    ranges = np.full(n, np.inf)
    hit = np.full(n, -1, dtype=np.int64)
    if b == 0 or n == 0:
        return ranges, hit
    if not dense:
        return prims.grid().cast(prims, origins, directions, max_range, parallel)
    rays_per_chunk = max(1, chunk // b)
    with np.errstate(divide="ignore", invalid="ignore"):      # 1/0 and 0·inf in the slabs
        for start in range(0, n, rays_per_chunk):
            stop = min(n, start + rays_per_chunk)
            o_W = origins if one_origin else origins[start:stop]
            d_W = directions[start:stop]
            m = stop - start
            best = which = None
            for kind, index, R, R_cols, p, half in prims.kind_groups:
                # Into the geometry frames: o_G = R_WGᵀ (o − p), d_G = R_WGᵀ d, as (3, g, m)
                # (matmul: einsum is slow here).
                o = np.matmul(o_W[None, :, :] - p, R).transpose(2, 0, 1)
                d = (d_W @ R_cols).reshape(m, len(index), 3).transpose(2, 1, 0)
                if kind == BOX:
                    t = _box_stacked(o, d, half)
                else:
                    t = _intersect_one(kind, tuple(o), tuple(d), tuple(half))
                if t.shape[1] != m:
                    t = np.broadcast_to(t, (len(index), m))
                first = index[np.argmin(t, axis=0)]
                t_min = t.min(axis=0)
                if best is None:
                    best, which = t_min, first
                    continue
                better = (t_min < best) | ((t_min == best) & (first < which))
                best[better], which[better] = t_min[better], first[better]
            found = (best <= max_range) & (best < np.inf)
            ranges[start:stop][found], hit[start:stop][found] = best[found], which[found]
    return ranges, hit


def fan_directions(axis_x, axis_y, angles):
    """Unit beam directions (F, A, 3): cos(a)·x_f + sin(a)·y_f for each frame f."""
    c, s = np.cos(angles), np.sin(angles)
    return c[None, :, None] * axis_x[:, None, :] + s[None, :, None] * axis_y[:, None, :]


def fan_beam_intervals(prims: Primitives, origins, axis_x, axis_y, angles, *, max_range=np.inf,
                       pad_distance=0.0, pad_angle=0.0):
    """The broad phase of :func:`cast_fans`: per (frame, primitive), the beams that may hit.

    Returns (first, last) beam indices, each (F, B); first > last where none
    can. ``angles`` must be evenly spaced and increasing. Conservative: every
    beam that can hit is inside (the exact test decides). With pads, beams
    that deviate from the nominal fan — their origins by up to
    ``pad_distance``, their directions by up to ``pad_angle`` — are covered
    too (a tilting scanner on a moving robot).
    """
    F, A, B = origins.shape[0], angles.size, len(prims)
    a0 = angles[0]
    step = (angles[-1] - angles[0]) / (A - 1) if A > 1 else 1.0
    first = np.zeros((F, B), np.int64)
    last = np.full((F, B), A - 1, np.int64)  # half-spaces: every beam
    bounded = np.flatnonzero(prims.bounded)
    if bounded.size == 0:
        return first, last
    axis_z = np.cross(axis_x, axis_y)
    # The corners in each frame's (x, y, z) fan axes: one matrix product,
    # (corners · axis) − (origin · axis), each (F, b, 8).
    corners = prims.corners_W[bounded].reshape(-1, 3)                    # (b·8, 3)
    axes = np.concatenate([axis_x, axis_y, axis_z], axis=0)              # (3F, 3)
    projected = (corners @ axes.T).reshape(bounded.size, 8, 3, F)
    offset = np.einsum("kfi,fi->kf", axes.reshape(3, F, 3), origins)    # (3, F)
    cx, cy, cz = (np.moveaxis(projected[:, :, k, :], 2, 0) - offset[k][:, None, None]
                  for k in range(3))
    # A convex primitive meets the plane only if its corners straddle it
    # (within the pad: a beam strays from the plane by at most this much) ...
    slack = pad_distance + (max_range if np.isfinite(max_range) else 1e6) * pad_angle
    meets = (cz.min(axis=2) <= slack) & (cz.max(axis=2) >= -slack)
    # ... and is in range only if its bounding sphere starts within max_range.
    centre = prims.p_WG[None, bounded] - origins[:, None, :]
    near = np.linalg.norm(centre, axis=2) - prims.bounding_radius[bounded][None]
    meets &= near <= max_range + pad_distance
    # The corners' angles about their mean direction: if every corner lies
    # within ±90° of it, the projected hull excludes the origin and the beams
    # that can hit lie between the extreme angles; otherwise every beam may.
    mx, my = cx.mean(axis=2), cy.mean(axis=2)
    theta_c = np.arctan2(my, mx)
    dot = cx * mx[..., None] + cy * my[..., None]
    rel_angle = np.arctan2(cy * mx[..., None] - cx * my[..., None], dot)
    bounded_view = np.all(dot > 0, axis=2)
    # A stray beam reaches a point at distance r off its nominal direction by
    # at most pad_angle + pad_distance / r; r ≥ near.
    widen = np.full(near.shape, float(pad_angle))
    if pad_distance > 0:
        ratio = np.clip(pad_distance / np.maximum(near, 1e-12), 0.0, 1.0)
        widen += np.where(near > pad_distance, np.arcsin(ratio), np.pi)
    bounded_view &= widen < np.pi / 4
    lo = theta_c + rel_angle.min(axis=2) - widen
    hi = theta_c + rel_angle.max(axis=2) + widen
    # An interval so wide that two 2π-shifts of it could meet the fan: every beam.
    bounded_view &= (hi - lo) < 2 * np.pi - (angles[-1] - angles[0])
    # Bring each interval next to the fan's angles (a 2π shift).
    shift = 2 * np.pi * np.round((0.5 * (lo + hi) - 0.5 * (angles[0] + angles[-1])) / (2 * np.pi))
    lo, hi = lo - shift, hi - shift
    i0 = np.where(bounded_view, np.ceil((lo - a0) / step - 1e-9), 0)
    i1 = np.where(bounded_view, np.floor((hi - a0) / step + 1e-9), A - 1)
    first[:, bounded] = np.clip(i0, 0, A).astype(np.int64)
    last[:, bounded] = np.where(meets, np.clip(i1, -1, A - 1), -1).astype(np.int64)
    return first, last


def cast_fans(prims: Primitives, origins, axis_x, axis_y, angles, *, max_range=np.inf,
              beam_origins=None, beam_directions=None):
    """Casts fans of beams; returns (ranges (F, A), hit index (F, A)).

    Frame f's nominal beam at angle a leaves ``origins[f]`` along
    cos(a)·``axis_x[f]`` + sin(a)·``axis_y[f]`` (orthonormal axes). Where the
    beams of a frame do not quite form that fan — each beam of a tilting
    scanner on a moving robot has its own time, so its own origin and pitch —
    pass each beam's ray as ``beam_origins`` and ``beam_directions`` (F, A, 3,
    unit directions): the nominal fans then only steer the broad phase, padded
    by how far the beams stray from them, and the exact test casts the beams.
    """
    origins = np.atleast_2d(np.asarray(origins, float))
    axis_x = np.atleast_2d(np.asarray(axis_x, float))
    axis_y = np.atleast_2d(np.asarray(axis_y, float))
    angles = np.asarray(angles, float)
    F, A = origins.shape[0], angles.size
    ranges = np.full((F, A), np.inf)
    hit = np.full((F, A), -1, dtype=np.int64)
    if len(prims) == 0 or F == 0 or A == 0:
        return ranges, hit
    cos_a, sin_a = np.cos(angles), np.sin(angles)
    per_beam = beam_origins is not None
    pad_distance = pad_angle = 0.0
    if per_beam:
        # Components (x, y, z), each (F, A): the exact test works on them.
        beam_origins = _components(beam_origins, F, A)
        beam_directions = _components(beam_directions, F, A)
        offset2 = sum((beam_origins[k] - origins[:, k:k + 1]) ** 2 for k in range(3))
        chord2 = sum((beam_directions[k] - (cos_a[None] * axis_x[:, k:k + 1]
                                            + sin_a[None] * axis_y[:, k:k + 1])) ** 2
                     for k in range(3))
        pad_distance = float(np.sqrt(offset2.max()))
        pad_angle = float(2 * np.arcsin(min(1.0, np.sqrt(chord2.max()) / 2)))
    first, last = fan_beam_intervals(prims, origins, axis_x, axis_y, angles, max_range=max_range,
                                     pad_distance=pad_distance, pad_angle=pad_angle)
    small = []
    for b in range(len(prims)):
        rows = np.flatnonzero(last[:, b] >= first[:, b])
        if rows.size == 0:
            continue
        # One dense block of (frames × beams) that holds every candidate:
        # broadcasting, no gathers; the exact test decides.
        f0, f1 = rows[0], rows[-1] + 1
        i0, i1 = first[rows, b].min(), last[rows, b].max() + 1
        if (f1 - f0) * (i1 - i0) < _SMALL_BLOCK:
            small.append((b, f0, f1, i0, i1))  # tested all together below
            continue
        R = prims.R_WG[b]
        if per_beam:
            p = prims.p_WG[b]
            ow = [beam_origins[j][f0:f1, i0:i1] - p[j] for j in range(3)]
            dw = [beam_directions[j][f0:f1, i0:i1] for j in range(3)]
            o, d = _to_geometry_frame(R, ow), _to_geometry_frame(R, dw)
        else:
            o_G = (origins[f0:f1] - prims.p_WG[b]) @ R               # (f, 3)
            x_G, y_G = axis_x[f0:f1] @ R, axis_y[f0:f1] @ R
            c, s = cos_a[None, i0:i1], sin_a[None, i0:i1]
            o = tuple(o_G[:, k:k + 1] for k in range(3))             # (f, 1) each
            d = tuple(c * x_G[:, k:k + 1] + s * y_G[:, k:k + 1] for k in range(3))  # (f, a)
        t = _intersect_one(prims.kind[b], o, d, prims.half[b])
        block = ranges[f0:f1, i0:i1]
        better = (t < block) & (t <= max_range)
        block[better] = t[better]
        hit[f0:f1, i0:i1][better] = b
    if small:
        if per_beam:
            rays_W = beam_origins, beam_directions
        else:
            rays_W = None
        _cast_small_blocks(prims, small, ranges, hit, rays_W, origins, axis_x, axis_y,
                           cos_a, sin_a, max_range)
    return ranges, hit


# Blocks of fewer (frame, beam) pairs than this are gathered and tested in one
# batch per kind: below it, numpy's per-call cost outweighs the gathers.
_SMALL_BLOCK = 1024


def _cast_small_blocks(prims, blocks, ranges, hit, rays_W, origins, axis_x, axis_y,
                       cos_a, sin_a, max_range):
    F, A = ranges.shape
    ray = np.concatenate([(np.arange(f0, f1)[:, None] * A + np.arange(i0, i1)[None, :]).ravel()
                          for _, f0, f1, i0, i1 in blocks])
    prim = np.repeat([b for b, *_ in blocks],
                     [(f1 - f0) * (i1 - i0) for _, f0, f1, i0, i1 in blocks])
    if rays_W is not None:
        ow = [c.reshape(-1)[ray] for c in rays_W[0]]
        dw = [c.reshape(-1)[ray] for c in rays_W[1]]
    else:
        frame, beam = np.divmod(ray, A)
        ow = [origins[frame, j] for j in range(3)]
        dw = [cos_a[beam] * axis_x[frame, j] + sin_a[beam] * axis_y[frame, j] for j in range(3)]
    p = prims.p_WG[prim]
    R = prims.R_WG[prim]
    ow = [ow[j] - p[:, j] for j in range(3)]
    o = [ow[0] * R[:, 0, k] + ow[1] * R[:, 1, k] + ow[2] * R[:, 2, k] for k in range(3)]
    d = [dw[0] * R[:, 0, k] + dw[1] * R[:, 1, k] + dw[2] * R[:, 2, k] for k in range(3)]
    half = prims.half[prim]
    kind = prims.kind[prim]
    t = np.full(ray.size, np.inf)
    for k in np.unique(kind):
        m = kind == k
        t[m] = _intersect_one(k, tuple(c[m] for c in o), tuple(c[m] for c in d),
                              tuple(half[m].T))
    best, which = _reduce_first_hit(ray, t, prim, F * A, max_range)
    flat_ranges, flat_hit = ranges.reshape(-1), hit.reshape(-1)
    better = best < flat_ranges
    flat_ranges[better] = best[better]
    flat_hit[better] = which[better]


def surface_normals(prims: Primitives, hit, points_W) -> np.ndarray:
    """Outward unit normals (n, 3) of the primitives ``hit`` (n,) at their surface points
    ``points_W`` (n, 3); zeros where ``hit`` is −1."""
    hit = np.asarray(hit, np.int64)
    points_W = np.asarray(points_W, float).reshape(-1, 3)
    normals = np.zeros_like(points_W)
    valid = hit >= 0
    if not valid.any():
        return normals
    b = hit[valid]
    R, half, kind = prims.R_WG[b], prims.half[b], prims.kind[b]
    p_G = np.matmul((points_W[valid] - prims.p_WG[b])[:, None, :], R)[:, 0]   # Rᵀ (p − p_WG)
    n_G = np.zeros_like(p_G)
    box = kind == BOX
    if box.any():                 # the face whose slab the point is deepest at
        ratio = np.abs(p_G[box]) / np.maximum(half[box], 1e-12)
        axis = np.argmax(ratio, axis=1)
        rows = np.nonzero(box)[0]
        n_G[rows, axis] = np.sign(p_G[box][np.arange(len(rows)), axis])
    cyl = kind == CYLINDER
    if cyl.any():                 # a cap, or the side radially
        p = p_G[cyl]
        radial = np.hypot(p[:, 0], p[:, 1])
        cap = np.abs(p[:, 2]) / np.maximum(half[cyl, 2], 1e-12) > radial / np.maximum(
            half[cyl, 0], 1e-12)
        side = np.column_stack([p[:, 0], p[:, 1], np.zeros(len(p))])
        n_G[cyl] = np.where(cap[:, None], np.column_stack(
            [np.zeros(len(p)), np.zeros(len(p)), np.sign(p[:, 2])]), side)
    sph = kind == SPHERE
    n_G[sph] = p_G[sph]
    n_G[kind == HALFSPACE] = (0.0, 0.0, 1.0)
    n_W = np.matmul(R, n_G[:, :, None])[:, :, 0]
    normals[valid] = n_W / np.maximum(np.linalg.norm(n_W, axis=1, keepdims=True), 1e-12)
    return normals


def surface_normal(prims: Primitives, index: int, point_W) -> tuple[float, float, float]:
    """:func:`surface_normals` for one point on primitive ``index``, in Python floats (a
    ranger asks for a few, one by one)."""
    R = prims.R_WG[index].tolist()
    p = prims.p_WG[index].tolist()
    half = prims.half[index].tolist()
    kind = int(prims.kind[index])
    rel = [point_W[0] - p[0], point_W[1] - p[1], point_W[2] - p[2]]
    q = [rel[0] * R[0][k] + rel[1] * R[1][k] + rel[2] * R[2][k] for k in range(3)]  # Rᵀ rel
    if kind == BOX:               # the face whose slab the point is deepest at
        ratio = [abs(q[k]) / max(half[k], 1e-12) for k in range(3)]
        axis = ratio.index(max(ratio))
        n = [0.0, 0.0, 0.0]
        n[axis] = math.copysign(1.0, q[axis]) if q[axis] != 0 else 0.0
    elif kind == CYLINDER:        # a cap, or the side radially
        radial = math.hypot(q[0], q[1])
        if abs(q[2]) / max(half[2], 1e-12) > radial / max(half[0], 1e-12):
            n = [0.0, 0.0, math.copysign(1.0, q[2]) if q[2] != 0 else 0.0]
        else:
            n = [q[0], q[1], 0.0]
    elif kind == SPHERE:
        n = q
    else:
        n = [0.0, 0.0, 1.0]
    w = [R[i][0] * n[0] + R[i][1] * n[1] + R[i][2] * n[2] for i in range(3)]
    norm = max(math.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]), 1e-12)
    return w[0] / norm, w[1] / norm, w[2] / norm

