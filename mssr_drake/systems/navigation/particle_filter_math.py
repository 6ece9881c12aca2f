"""Global localization's particle filter (Monte Carlo localization), as plain functions on numpy
arrays, the per-particle loops compiled with Numba (docs/localization.md).

The AMCL class (Thrun, Burgard & Fox, *Probabilistic Robotics*, ch. 8; Nav2's ``nav2_amcl``),
with its known weak points done as the book has them rather than as AMCL ships them:

- :func:`sample_free_poses`: poses drawn uniformly over the map's known free space, headings
  uniform (the uniform prior, and the augmented filter's injections);
- :func:`motion_update`: the odometry motion model (rot1, trans, rot2 with the four α
  noises, Table 5.6);
- :func:`log_weights`: the likelihood field (AMCL's ``likelihood_field_prob``: the beams'
  log-likelihoods summed, then tempered by the beams' correlation — not AMCL's ad-hoc Σp³);
- :func:`low_variance_resample`: the systematic resampler (Table 4.4), O(N), where AMCL's
  linear scan per sample is O(N²);
- :func:`kld_sample_count`: Fox's KLD-sampling bound with the normal quantile z (Nav2's
  ``pf_z`` 0.99 is a probability where the formula wants ≈ 3: navigation2 #4190);
- :func:`kld_resample`: resampling that stops at the KLD bound for the bins the new set fills
  (0.5 m × 0.5 m × 10°), between a minimum and a maximum;
- augmented MCL (Table 8.3): running averages ``w_slow``, ``w_fast`` of the mean likelihood
  (per beam, so that their ratio does not depend on how many beams a frame has), and a fraction
  max(0, 1 − w_fast/w_slow) of the resampled set replaced by free-space poses;
- :func:`clusters`: the particle set's modes (weight, mean, covariance), which say whether the
  filter has one pose (``tracking``), several (``ambiguous``) or none yet (``global``); angles
  are averaged on the circle, so nothing breaks at ±π (navigation #27, #869, #1160).
"""

import dataclasses as dc
import math

import numpy as np
from numba import njit

#: The KLD-sampling histogram's bins (AMCL's kd-tree leaves): 0.5 m × 0.5 m × 10°.
KLD_BIN_XY = 0.5
KLD_BIN_THETA = math.radians(10.0)


def sample_free_poses(free: np.ndarray, origin, resolution: float, n: int,
                      rng: np.random.Generator) -> np.ndarray:
    """``n`` poses (n, 3) uniform over the ``free`` cells (each cell's area uniformly) and
    uniform in heading."""
    cells = np.flatnonzero(np.asarray(free, bool).ravel())
    if not len(cells):
        raise ValueError("sample_free_poses: the map has no free cell")
    pick = cells[rng.integers(0, len(cells), n)]
    i, j = np.divmod(pick, free.shape[1])
    u = rng.random((n, 2))
    return np.column_stack([origin[0] + (j + u[:, 0]) * resolution,
                            origin[1] + (i + u[:, 1]) * resolution,
                            rng.uniform(-math.pi, math.pi, n)])


def motion_update(particles: np.ndarray, delta, alphas, rng: np.random.Generator) -> np.ndarray:
    """Each particle moved by the odometry's motion ``delta`` = (dx, dy, dθ) (in the robot's
    frame at the motion's start), with the odometry motion model's noise: rot1, trans, rot2
    each perturbed by a normal of variance α₁rot² + α₂trans² (rotations) and α₃trans² +
    α₄(rot1² + rot2²) (translation) — *Probabilistic Robotics* Table 5.6, as AMCL's
    ``diff`` model."""
    dx, dy, dth = (float(v) for v in delta)
    trans = math.hypot(dx, dy)
    # A turn in place has no direction of travel: rot1 is 0 then (AMCL does the same below
    # 1 cm), so that noise does not spin the particles.
    rot1 = math.atan2(dy, dx) if trans > 0.01 else 0.0
    rot2 = math.atan2(math.sin(dth - rot1), math.cos(dth - rot1))
    # (a backward move is a forward one turned by π: the smaller rotations)
    rot1_n = min(abs(rot1), abs(math.pi - abs(rot1)))
    rot2_n = min(abs(rot2), abs(math.pi - abs(rot2)))
    a1, a2, a3, a4 = alphas
    n = len(particles)
    s_rot1 = math.sqrt(a1 * rot1_n ** 2 + a2 * trans ** 2)
    s_trans = math.sqrt(a3 * trans ** 2 + a4 * (rot1_n ** 2 + rot2_n ** 2))
    s_rot2 = math.sqrt(a1 * rot2_n ** 2 + a2 * trans ** 2)
    r1 = rot1 - rng.normal(0.0, 1.0, n) * s_rot1
    tr = trans - rng.normal(0.0, 1.0, n) * s_trans
    r2 = rot2 - rng.normal(0.0, 1.0, n) * s_rot2
    out = np.empty_like(particles)
    heading = particles[:, 2] + r1
    out[:, 0] = particles[:, 0] + tr * np.cos(heading)
    out[:, 1] = particles[:, 1] + tr * np.sin(heading)
    out[:, 2] = np.arctan2(np.sin(heading + r2), np.cos(heading + r2))
    return out


@njit(cache=True)
def _log_weights(particles, points, rays, packed, ox, oy, res, low, back_face):
    n = particles.shape[0]
    ny, nx = packed.shape[0], packed.shape[1]
    out = np.empty(n)
    for k in range(n):
        c, s = math.cos(particles[k, 2]), math.sin(particles[k, 2])
        x, y = particles[k, 0], particles[k, 1]
        total = 0.0
        for p in range(points.shape[0]):
            qx = c * points[p, 0] - s * points[p, 1] + x
            qy = s * points[p, 0] + c * points[p, 1] + y
            ux = c * rays[p, 0] - s * rays[p, 1]
            uy = s * rays[p, 0] + c * rays[p, 1]
            j = int(math.floor((qx - ox) / res))
            i = int(math.floor((qy - oy) / res))
            if 0 <= i < ny and 0 <= j < nx and \
                    packed[i, j, 1] * ux + packed[i, j, 2] * uy <= back_face:
                total += packed[i, j, 0]
            else:
                total += low
        out[k] = total
    return out


#: The side of the tiles :func:`log_weights` orders the particles by [cells] (16 cells of 16
#: bytes a row: a tile's rows are a few cache lines each).
TILE_CELLS = 16


def pack_field(table, normals=None) -> np.ndarray:
    """(ny, nx, 4) float32: each cell's score and outward normal (x, y) side by side (and a
    pad), so that a point's lookup reads one 16-byte run of memory, not two arrays far apart
    (at 10⁵ particles the lookups are cache misses, and half of them went)."""
    table = np.asarray(table)
    out = np.zeros(table.shape + (4,), np.float32)
    out[..., 0] = table
    if normals is not None:
        out[..., 1:3] = normals
    return out


def log_weights(particles, points, table, origin, resolution: float, low: float, *,
                rays=None, normals=None, back_face: float = 0.3, packed=None) -> np.ndarray:
    """Each particle's log-likelihood of the scan ``points`` (k, 2, in the robot's frame): the
    sum of the cell scores ``table`` where its points fall (``low`` off the map, and — given
    the beams' unit directions ``rays`` and the field's outward ``normals`` — on a face turned
    away from the beam, which it would have had to pass through). ``packed``: the table and
    normals as :func:`pack_field` makes them, once per map (``table`` and ``normals`` are then
    not read)."""
    points = np.ascontiguousarray(points, float).reshape(-1, 2)
    rays = np.zeros_like(points) if rays is None else np.ascontiguousarray(rays, float)
    if packed is None:
        packed = pack_field(table, normals)
    particles = np.asarray(particles, float)
    # In the order of the map's tiles the particles stand on: neighbours read the same part
    # of the table, still in the cache (spread over a building, each lookup missed it).
    tile = TILE_CELLS * float(resolution)
    tiles = (np.floor((particles[:, 1] - origin[1]) / tile) * (packed.shape[1] // TILE_CELLS + 1)
             + np.floor((particles[:, 0] - origin[0]) / tile))
    order = np.argsort(tiles, kind="stable")
    out = np.empty(len(particles))
    out[order] = _log_weights(np.ascontiguousarray(particles[order]), points, rays, packed,
                              float(origin[0]), float(origin[1]), float(resolution), float(low),
                              float(back_face))
    return out


def normalized(log_w: np.ndarray) -> np.ndarray:
    """Weights from log-weights (normalised; uniform where all are −inf)."""
    log_w = np.asarray(log_w, float)
    top = np.max(log_w) if len(log_w) else 0.0
    if not np.isfinite(top):
        return np.full(len(log_w), 1.0 / max(len(log_w), 1))
    w = np.exp(log_w - top)
    return w / w.sum()


def mean_log_likelihood(log_w: np.ndarray) -> float:
    """log of the particles' mean likelihood, log((1/N) Σ exp(log_w))."""
    top = float(np.max(log_w))
    return top + math.log(float(np.mean(np.exp(log_w - top))))


def low_variance_resample(weights: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """The systematic (low-variance) resampler: ``n`` indices, one random offset, O(N + n)."""
    cumulative = np.cumsum(weights)
    cumulative[-1] = 1.0
    u = (rng.random() + np.arange(n)) / n
    return np.searchsorted(cumulative, u, side="left")


def kld_sample_count(bins: int, epsilon: float, z: float) -> int:
    """Fox's KLD-sampling bound: the particles that keep the sample-based estimate within
    ``epsilon`` (KL divergence) of the true posterior with the probability whose normal
    quantile is ``z``, for ``bins`` occupied histogram bins (AMCL's ``pf_resample_limit``)."""
    if bins <= 1:
        return 1
    k = bins - 1
    b = 2.0 / (9.0 * k)
    return int(math.ceil(k / (2.0 * epsilon) * (1.0 - b + math.sqrt(b) * z) ** 3))


def kld_sample_counts(bins, epsilon: float, z: float) -> np.ndarray:
    """:func:`kld_sample_count` of each of an array of ``bins`` counts (vectorised)."""
    bins = np.asarray(bins, np.int64)
    k = np.maximum(bins - 1, 1).astype(float)
    b = 2.0 / (9.0 * k)
    n = np.ceil(k / (2.0 * epsilon) * (1.0 - b + np.sqrt(b) * z) ** 3).astype(np.int64)
    return np.where(bins <= 1, 1, n)


def kld_bins(particles: np.ndarray) -> np.ndarray:
    """Each particle's KLD histogram bin as one integer."""
    bx = np.floor(particles[:, 0] / KLD_BIN_XY).astype(np.int64)
    by = np.floor(particles[:, 1] / KLD_BIN_XY).astype(np.int64)
    bt = np.floor((particles[:, 2] + math.pi) / KLD_BIN_THETA).astype(np.int64)
    return (bx * 100_003 + by) * 64 + bt


def kld_resample(particles, weights, rng, *, min_particles: int, max_particles: int,
                 epsilon: float, z: float) -> np.ndarray:
    """A new set drawn by the low-variance resampler from ``particles`` with ``weights``, as
    many as the KLD bound asks for the bins it fills (:func:`kld_sample_count`), within
    [``min_particles``, ``max_particles``]: ``max_particles`` systematic draws in a random
    order, the first n kept, n the first count that meets the bound of its own bins."""
    draws = particles[low_variance_resample(weights, max_particles, rng)]
    draws = draws[rng.permutation(max_particles)]
    _, first = np.unique(kld_bins(draws), return_index=True)
    first.sort()
    counts = np.arange(1, max_particles + 1)
    bins = np.searchsorted(first, counts, side="left")      # distinct bins among the first n
    ok = np.flatnonzero(counts >= np.maximum(kld_sample_counts(bins, epsilon, z),
                                             min_particles))
    n = int(ok[0]) + 1 if len(ok) else max_particles
    return draws[:n].copy()


@dc.dataclass(frozen=True)
class Cluster:
    """One mode of the particle set: its ``weight``, weighted ``mean`` pose (the heading the
    circular mean) and ``covariance`` (the heading's deviations wrapped about the mean)."""

    weight: float
    mean: np.ndarray
    covariance: np.ndarray
    count: int


def circular_mean(theta, weights) -> float:
    return float(math.atan2(np.sum(weights * np.sin(theta)), np.sum(weights * np.cos(theta))))


def _cluster_of(p: np.ndarray, w: np.ndarray) -> Cluster:
    total = float(w.sum())
    ww = w / total
    mean = np.array([ww @ p[:, 0], ww @ p[:, 1], circular_mean(p[:, 2], ww)])
    d = p - mean
    d[:, 2] = np.arctan2(np.sin(d[:, 2]), np.cos(d[:, 2]))
    cov = (d * ww[:, None]).T @ d
    return Cluster(weight=total, mean=mean, covariance=cov, count=len(p))


def clusters(particles: np.ndarray, weights: np.ndarray, *, radius: float = 1.0,
             angle: float = math.radians(30.0), at_most: int = 5,
             bin_size: float = KLD_BIN_XY) -> list[Cluster]:
    """The set's modes, heaviest first: round the heaviest 0.5 m bin, the particles within
    ``radius`` of its weighted centre and ``angle`` of its mean heading make a cluster; those
    taken out, the next. Stops after ``at_most`` clusters or when what is left weighs < 1%."""
    p = np.asarray(particles, float)
    w = np.asarray(weights, float).copy()
    left = np.ones(len(p), bool)
    out = []
    bx = np.floor(p[:, 0] / bin_size).astype(np.int64)
    by = np.floor(p[:, 1] / bin_size).astype(np.int64)
    key = bx * 1_000_003 + by
    while len(out) < at_most and w[left].sum() > 0.01:
        keys, inverse = np.unique(key[left], return_inverse=True)
        mass = np.bincount(inverse, weights=w[left])
        top = keys[int(np.argmax(mass))]
        members = left & (key == top)
        seed = _cluster_of(p[members], w[members])
        dth = np.arctan2(np.sin(p[:, 2] - seed.mean[2]), np.cos(p[:, 2] - seed.mean[2]))
        near = left & (np.hypot(p[:, 0] - seed.mean[0], p[:, 1] - seed.mean[1]) <= radius) \
            & (np.abs(dth) <= angle)
        near |= members
        out.append(_cluster_of(p[near], w[near]))
        left &= ~near
    return out
