"""Localization on a known map by the laser alone: the likelihood field, a frame's points, and
the scan matcher — plain functions on numpy arrays, the hot loops compiled with Numba
(docs/localization.md).

- :func:`likelihood_field`: the map's signed distance to its obstacles (an exact Euclidean
  distance transform, made once per map) and the log-likelihood of a laser return in each
  cell, the likelihood-field model of AMCL (Thrun et al., *Probabilistic Robotics* §6.4):
  ``p = z_hit·exp(−d²/2σ²) + z_rand/max_range``.
- :func:`frame_points`: the returns of one LMS frame whose 3D point lies in the localizer's
  height band (each beam at its own pitch and time, as the projector sees it), as 2D points
  in the robot's frame at one reference time, the robot's motion between the beams taken
  out with the odometry.
- :func:`match_window`: the correlative scan matcher of Olson ("Real-time correlative scan
  matching", ICRA 2009): the scan's log-likelihood at every pose of a window (x, y on the
  map's cells, θ in steps that move the farthest point by one cell) round a prior, then
  :func:`refine`, a robust Gauss–Newton fit on the bilinear signed distance (sub-cell), and a
  covariance from the cost surface: its curvature at the optimum where it is curved, and the
  spread of the window's surface where it is flat (a corridor's axis).
- :func:`match_global`: the same scan's best pose over the whole map and every heading by
  branch and bound on max-pooled tables (Olson §IV-B; Cartographer's
  ``fast_correlative_scan_matcher_2d``), and the best pose of the second mode — how the
  localizer finds itself with no prior, and tells a symmetric building from a known place.
"""

import dataclasses as dc
import math

import numpy as np
from numba import njit

from mssr_drake.copying import Shared, freeze

# ---------------------------------------------------------------------------
# The likelihood field

#: The field's distances are clipped here [m]: beyond, a return is an outlier anyway.
MAX_FIELD_DISTANCE = 2.0


@njit(cache=True)
def _edt_1d(f, n, d, v, z):
    # Felzenszwalb & Huttenlocher (2012), "Distance transforms of sampled functions": the
    # lower envelope of the parabolas (q − v)² + f(v), in O(n).
    k = 0
    v[0] = 0
    z[0] = -1e30
    z[1] = 1e30
    for q in range(1, n):
        s = ((f[q] + q * q) - (f[v[k]] + v[k] * v[k])) / (2.0 * q - 2.0 * v[k])
        while s <= z[k]:
            k -= 1
            s = ((f[q] + q * q) - (f[v[k]] + v[k] * v[k])) / (2.0 * q - 2.0 * v[k])
        k += 1
        v[k] = q
        z[k] = s
        z[k + 1] = 1e30
    k = 0
    for q in range(n):
        while z[k + 1] < q:
            k += 1
        d[q] = (q - v[k]) * (q - v[k]) + f[v[k]]


@njit(cache=True)
def squared_distance_transform(feature):
    """The squared Euclidean distance [cells²] from each cell's centre to the nearest
    ``feature`` cell's centre (exact; 1e20 where there is none)."""
    ny, nx = feature.shape
    big = 1e20
    m = max(ny, nx)
    f = np.empty(m)
    d = np.empty(m)
    v = np.empty(m, np.int64)
    z = np.empty(m + 1)
    g = np.empty((ny, nx))
    for j in range(nx):
        for i in range(ny):
            f[i] = 0.0 if feature[i, j] else big
        _edt_1d(f, ny, d, v, z)
        for i in range(ny):
            g[i, j] = d[i]
    for i in range(ny):
        for j in range(nx):
            f[j] = g[i, j]
        _edt_1d(f, nx, d, v, z)
        for j in range(nx):
            g[i, j] = min(d[j], big)
    return g


def signed_distance(occupied: np.ndarray, resolution: float,
                    max_distance: float = MAX_FIELD_DISTANCE) -> np.ndarray:
    """The distance [m] from each cell's centre to the obstacles' surface: the boundary of the
    occupied cells' squares — positive outside, negative inside, within ±``max_distance``.

    The centre of a free cell beside an occupied one is half a cell from the face, that of
    the occupied one half a cell inside it: interpolated between them (:func:`refine`), the
    field is zero on the face, where a laser return lies — a field of distances to the
    occupied cells' centres would pull every return half a cell into the wall.
    """
    occupied = np.ascontiguousarray(occupied, bool)
    half = 0.5 * resolution
    if not occupied.any():
        return np.full(occupied.shape, max_distance)
    outside = np.sqrt(squared_distance_transform(occupied)) * resolution - half
    if occupied.all():
        return np.full(occupied.shape, -max_distance)
    inside = np.sqrt(squared_distance_transform(~occupied)) * resolution - half
    return np.clip(np.where(occupied, -inside, outside), -max_distance, max_distance)


def beam_log_likelihood(distance, sigma: float, z_hit: float, z_rand: float,
                        max_range: float):
    """The log-likelihood of a return ``distance`` [m] from the nearest obstacle: AMCL's
    likelihood field, ``log(z_hit·exp(−d²/2σ²) + z_rand/max_range)``."""
    d = np.asarray(distance, float)
    return np.log(z_hit * np.exp(-0.5 * (d / sigma) ** 2) + z_rand / max_range)


@dc.dataclass(frozen=True)
class LikelihoodField(Shared):
    """The likelihood field of one map, made once (:func:`likelihood_field`).

    ``signed_distance`` [m] (ny, nx) and ``score``, the log-likelihood of a return in each
    cell (its centre's distance), on the map's cells: cell (i, j) is row i (y), column j (x),
    its lower-left corner at ``origin`` + (j, i)·``resolution``, as in
    :class:`~mssr_drake.messages.OccupancyGrid`. ``normals`` (ny, nx, 2): each cell's outward
    normal (the field's gradient, unit; zero where it has none, as in a wall's middle), which
    tells a wall's two faces apart. ``free`` marks the cells a robot may stand in (the map's
    known free space: where a particle filter draws poses). ``low`` is the score of a return
    off the map, or farther than the field reaches, or on a face turned away from the beam.
    """

    origin: np.ndarray
    resolution: float
    signed_distance: np.ndarray
    score: np.ndarray
    normals: np.ndarray
    free: np.ndarray
    sigma: float
    z_hit: float
    z_rand: float
    max_range: float
    low: float

    def __post_init__(self):
        freeze(self.origin, self.signed_distance, self.score, self.normals, self.free)

    @property
    def shape(self) -> tuple[int, int]:
        return self.score.shape

    def scores_for(self, sigma: float) -> np.ndarray:
        """The cells' scores for another σ (the particle filter's wider one)."""
        return beam_log_likelihood(np.abs(self.signed_distance), sigma, self.z_hit,
                                   self.z_rand, self.max_range)

    def distance_at(self, xy) -> np.ndarray:
        """The signed distance [m] at world points (..., 2), bilinear; +max off the map."""
        xy = np.asarray(xy, float)
        flat = xy.reshape(-1, 2)
        out = np.empty(len(flat))
        _distances_at(self.signed_distance, self.origin[0], self.origin[1], self.resolution,
                      flat, out)
        return out.reshape(xy.shape[:-1])


def likelihood_field(occupied, free, origin, resolution: float, *, sigma: float,
                     z_hit: float, z_rand: float, max_range: float) -> LikelihoodField:
    """The likelihood field of a map whose ``occupied`` cells are obstacles and whose ``free``
    cells are known free (both (ny, nx) bool, row 0 at ``origin``'s y)."""
    sd = signed_distance(occupied, resolution)
    score = beam_log_likelihood(np.abs(sd), sigma, z_hit, z_rand, max_range)
    low = float(beam_log_likelihood(MAX_FIELD_DISTANCE, sigma, z_hit, z_rand, max_range))
    return LikelihoodField(origin=np.asarray(origin, float)[:2].copy(),
                           resolution=float(resolution),
                           signed_distance=sd, score=score, normals=outward_normals(sd, resolution),
                           free=np.ascontiguousarray(free, bool).copy(), sigma=float(sigma),
                           z_hit=float(z_hit), z_rand=float(z_rand), max_range=float(max_range),
                           low=low)


#: A return lies on a face turned away from its beam (the far face of a wall, which the beam
#: would have had to pass through) when the face's outward normal and the beam's direction
#: agree by more than this cosine.
BACK_FACE = 0.3


def outward_normals(sd: np.ndarray, resolution: float) -> np.ndarray:
    """Each cell's outward normal (ny, nx, 2): the signed distance's gradient made unit where
    it is clear (a wall's middle, or a point between two walls, has none: zero there)."""
    gy, gx = np.gradient(sd, resolution)
    norm = np.hypot(gx, gy)
    clear = (norm > 0.5) & (np.abs(sd) < MAX_FIELD_DISTANCE)
    out = np.zeros(sd.shape + (2,))
    out[clear, 0] = gx[clear] / norm[clear]
    out[clear, 1] = gy[clear] / norm[clear]
    return out


def unit_rays(directions) -> np.ndarray:
    """The beams' horizontal directions (k, 2), unit (zero where there is none)."""
    d = np.asarray(directions, float).reshape(-1, 2)
    n = np.hypot(d[:, 0], d[:, 1])
    return np.where(n[:, None] > 0, d / np.maximum(n, 1e-12)[:, None], 0.0)


# ---------------------------------------------------------------------------
# A frame's points


def frame_points(scan, relative_poses, geometry, *, band: tuple[float, float],
                 min_range: float = 0.1, max_range: float = 8.0):
    """The returns of ``scan`` whose 3D point lies in the height ``band`` (base frame: z up
    from the floor), as 2D points in the robot's frame at the reference time.

    ``relative_poses`` (n_beams, 3): where the base was at each beam's time, in the base's
    frame at the reference time (the odometry's motion; zeros for a robot at rest). Returns
    (points (k, 2), directions (k, 2): each point's horizontal change per metre of range —
    what a range bias moves it by —, beam indices (k,)).
    """
    r = np.asarray(scan.ranges, float)
    if not len(r):
        return np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0, np.int64)
    (ox, oy, oz), (dx, dy, dz) = geometry.laser_rays_in_base(scan.pitch, scan.angles)
    with np.errstate(invalid="ignore"):
        z = oz + r * dz
        keep = (np.isfinite(r) & (r >= min_range) & (r < max_range) & (z > band[0])
                & (z < band[1]))
    index = np.flatnonzero(keep)
    px, py = ox[index] + r[index] * dx[index], oy[index] + r[index] * dy[index]
    rel = np.asarray(relative_poses, float).reshape(-1, 3)[index]
    c, s = np.cos(rel[:, 2]), np.sin(rel[:, 2])
    points = np.column_stack([rel[:, 0] + c * px - s * py, rel[:, 1] + s * px + c * py])
    directions = np.column_stack([c * dx[index] - s * dy[index], s * dx[index] + c * dy[index]])
    return points, directions, index


def thin_points(n: int, at_most: int) -> np.ndarray:
    """At most ``at_most`` of ``n`` points' indices, evenly spread over them (all if fewer)."""
    if n <= at_most:
        return np.arange(n)
    return np.unique(np.linspace(0, n - 1, at_most).round().astype(np.int64))


def angular_step(resolution: float, points) -> float:
    """Olson's angular step: the farthest point moves by one cell [rad] (at most 1°)."""
    reach = float(np.max(np.hypot(points[:, 0], points[:, 1]))) if len(points) else 1.0
    return min(math.radians(1.0), resolution / max(reach, resolution))


# ---------------------------------------------------------------------------
# The correlative search over a window


@njit(cache=True)
def _window_scores(table, normals, ox, oy, res, low, points, rays, x0, y0, th0, thetas, na,
                   nb):
    nt = thetas.shape[0]
    ny, nx = table.shape
    out = np.zeros((nt, 2 * nb + 1, 2 * na + 1))
    for k in range(nt):
        c, s = math.cos(th0 + thetas[k]), math.sin(th0 + thetas[k])
        for p in range(points.shape[0]):
            qx = c * points[p, 0] - s * points[p, 1] + x0
            qy = s * points[p, 0] + c * points[p, 1] + y0
            ux = c * rays[p, 0] - s * rays[p, 1]
            uy = s * rays[p, 0] + c * rays[p, 1]
            cj = int(math.floor((qx - ox) / res))
            ci = int(math.floor((qy - oy) / res))
            for b in range(-nb, nb + 1):
                i = ci + b
                row_in = 0 <= i < ny
                for a in range(-na, na + 1):
                    j = cj + a
                    if row_in and 0 <= j < nx and \
                            normals[i, j, 0] * ux + normals[i, j, 1] * uy <= BACK_FACE:
                        out[k, b + nb, a + na] += table[i, j]
                    else:
                        out[k, b + nb, a + na] += low
    return out


@dc.dataclass(frozen=True)
class WindowSurface:
    """The scan's log-likelihood over a window of poses: ``scores`` (θ, y, x) at the offsets
    ``thetas`` [rad] and (a, b)·``step`` [m] from ``prior``."""

    prior: np.ndarray
    thetas: np.ndarray
    step: float
    half: tuple[int, int]           # (na, nb): the x and y offsets run −n … n cells
    scores: np.ndarray

    def pose(self, k: int, b: int, a: int) -> np.ndarray:
        na, nb = self.half
        return self.prior + np.array([(a - na) * self.step, (b - nb) * self.step, self.thetas[k]])

    def best(self) -> tuple[np.ndarray, float]:
        k, b, a = np.unravel_index(int(np.argmax(self.scores)), self.scores.shape)
        return self.pose(k, b, a), float(self.scores[k, b, a])

    def distribution(self, temperature: float):
        """(offsets (n, 3) from the prior, probabilities (n,)) of the surface tempered by
        ``temperature`` (exp(score/temperature), normalised)."""
        na, nb = self.half
        k, b, a = np.meshgrid(np.arange(len(self.thetas)), np.arange(2 * nb + 1),
                              np.arange(2 * na + 1), indexing="ij")
        offsets = np.stack([(a - na) * self.step, (b - nb) * self.step, self.thetas[k]],
                           axis=-1).reshape(-1, 3)
        s = self.scores.reshape(-1) / temperature
        w = np.exp(s - s.max())
        return offsets, w / w.sum()


def match_window(field: LikelihoodField, points, prior, *, half_width: float,
                 half_angle: float, theta_step: float | None = None,
                 rays=None) -> WindowSurface:
    """The scan's log-likelihood (the sum of its points' cell scores) at every pose of the
    window ``prior`` ± ``half_width`` [m] (on the map's cells) ± ``half_angle`` [rad] (in
    Olson's steps, or ``theta_step``). With the beams' directions ``rays`` (k, 2, in the
    robot's frame), a point on a face turned away from its beam scores ``low``."""
    points = np.ascontiguousarray(points, float).reshape(-1, 2)
    rays = (np.zeros_like(points) if rays is None
            else np.ascontiguousarray(unit_rays(rays), float))
    res = field.resolution
    step = angular_step(res, points) if theta_step is None else theta_step
    nt = max(0, int(math.ceil(half_angle / step - 1e-9)))
    thetas = np.arange(-nt, nt + 1) * step
    n = max(0, int(math.ceil(half_width / res - 1e-9)))
    prior = np.asarray(prior, float)
    scores = _window_scores(field.score, field.normals, field.origin[0], field.origin[1], res,
                            field.low, points, rays, prior[0], prior[1], prior[2], thetas, n, n)
    return WindowSurface(prior=prior.copy(), thetas=thetas, step=res, half=(n, n),
                         scores=scores)


def surface_covariance(surface: WindowSurface, temperature: float):
    """Olson's covariance of the tempered surface over the window: (mean offset (3,),
    covariance (3, 3)); the discretisation's own variance (a step²/12) added."""
    offsets, p = surface.distribution(temperature)
    mean = p @ offsets
    centred = offsets - mean
    cov = (centred * p[:, None]).T @ centred
    dth = surface.thetas[1] - surface.thetas[0] if len(surface.thetas) > 1 else 0.0
    cov += np.diag([surface.step ** 2 / 12, surface.step ** 2 / 12, dth ** 2 / 12])
    return mean, cov


def _far_mass(offsets, p, directions, exclude, exclude_angle):
    """The offsets from the surface's best pose off ``directions`` (3, k orthonormal), and
    which lie farther than ``exclude`` [m] or ``exclude_angle`` [rad] from it."""
    d = offsets - offsets[int(np.argmax(p))]
    if directions.size:
        d = d - (d @ directions) @ directions.T
    return d, (np.hypot(d[:, 0], d[:, 1]) > exclude) | (np.abs(d[:, 2]) > exclude_angle)


def _as_directions(flat) -> np.ndarray:
    return (np.zeros((3, 0)) if flat is None or not np.size(flat)
            else np.asarray(flat, float).reshape(3, -1))


def second_mode(surface: WindowSurface, temperature: float, *, exclude: float,
                exclude_angle: float, flat=None) -> float:
    """The tempered surface's mass farther than ``exclude`` [m] or ``exclude_angle`` [rad]
    from its best pose: how much of it says the scan fits elsewhere in the window. ``flat``
    (3, k): directions the match leaves unconstrained (a corridor's axis), along which a pose
    elsewhere is no second mode — it is the match's flat direction, measured not at all."""
    offsets, p = surface.distribution(temperature)
    _, far = _far_mass(offsets, p, _as_directions(flat), exclude, exclude_angle)
    return float(p[far].sum())


def ambiguous_directions(surface: WindowSurface, temperature: float, *, exclude: float,
                         exclude_angle: float, flat=None, share: float = 0.1) -> np.ndarray:
    """(3, k) unit directions along which the window holds a second mode: while more than
    ``share`` of the tempered surface's mass lies farther than ``exclude`` [m] or
    ``exclude_angle`` [rad] from its best pose (:func:`second_mode`, off the ``flat``
    directions and those found so far), the principal direction of that far mass (its second
    moment about the best pose, so a pair of modes either side counts as one direction).

    The scan fits as well at a pose displaced along these: the match cannot tell the modes
    apart there, and measures only where they agree — the directions are left
    UNCONSTRAINED, as a corridor's axis is (the surface's whole spread instead would claim
    centimetres where the fit knows a millimetre, and still not cover the wrong mode)."""
    offsets, p = surface.distribution(temperature)
    U = _as_directions(flat)
    found = np.zeros((3, 0))
    while U.shape[1] + found.shape[1] < 3:
        W = np.column_stack([U, found])
        d, far = _far_mass(offsets, p, W, exclude, exclude_angle)
        if p[far].sum() <= share:
            break
        u = np.linalg.eigh((d[far] * p[far, None]).T @ d[far])[1][:, -1]
        u = u - W @ (W.T @ u)                   # (⊥ the span so far, to rounding)
        found = np.column_stack([found, u / np.linalg.norm(u)])
    return found


def unconstrained_directions(covariance) -> np.ndarray:
    """(3, k): the unit directions that ``covariance`` leaves UNCONSTRAINED."""
    return _directions(covariance)[1]


def _directions(covariance):
    """The unit directions (3, k) that ``covariance`` measures, and those it leaves
    UNCONSTRAINED."""
    lam, V = np.linalg.eigh(0.5 * (np.asarray(covariance) + np.asarray(covariance).T))
    flat = lam >= 0.1 * UNCONSTRAINED
    return V[:, ~flat], V[:, flat]


# ---------------------------------------------------------------------------
# The refinement


@njit(cache=True)
def _bilinear(sd, ox, oy, res, x, y):
    # The signed distance at (x, y) interpolated between the four nearest cell centres, and
    # its gradient; (max, 0, 0, False) off the map.
    ny, nx = sd.shape
    u = (x - ox) / res - 0.5
    v = (y - oy) / res - 0.5
    j0 = int(math.floor(u))
    i0 = int(math.floor(v))
    if j0 < 0 or i0 < 0 or j0 + 1 >= nx or i0 + 1 >= ny:
        return 2.0, 0.0, 0.0, False
    fu, fv = u - j0, v - i0
    d00, d01 = sd[i0, j0], sd[i0, j0 + 1]
    d10, d11 = sd[i0 + 1, j0], sd[i0 + 1, j0 + 1]
    d = (d00 * (1 - fu) + d01 * fu) * (1 - fv) + (d10 * (1 - fu) + d11 * fu) * fv
    gx = ((d01 - d00) * (1 - fv) + (d11 - d10) * fv) / res
    gy = ((d10 - d00) * (1 - fu) + (d11 - d01) * fu) / res
    return d, gx, gy, True


@njit(cache=True)
def _distances_at(sd, ox, oy, res, xy, out):
    for p in range(xy.shape[0]):
        d, _, _, _ = _bilinear(sd, ox, oy, res, xy[p, 0], xy[p, 1])
        out[p] = d


@njit(cache=True)
def _normal_equations(sd, ox, oy, res, points, directions, x, y, th, sigma, z_hit, rand,
                      near):
    # H = Σ w JᵀJ, g = Σ w d J over the points (w the inlier probability, J = ∂d/∂pose), the
    # range bias column B = Σ w J ∂d/∂b, Σ w d², Σ w, and the points within ``near`` of the
    # surface; R holds the range bias's own sums (Σ w (∂d/∂b)², Σ w d ∂d/∂b).
    c, s = math.cos(th), math.sin(th)
    H = np.zeros((3, 3))
    g = np.zeros(3)
    B = np.zeros(3)
    R = np.zeros(2)
    sw = 0.0
    swd2 = 0.0
    cost = 0.0
    inliers = 0
    J = np.zeros(3)
    for p in range(points.shape[0]):
        px, py = points[p, 0], points[p, 1]
        qx = c * px - s * py + x
        qy = s * px + c * py + y
        d, gx, gy, ok = _bilinear(sd, ox, oy, res, qx, qy)
        if not ok:
            cost -= math.log(rand)
            continue
        ux = c * directions[p, 0] - s * directions[p, 1]
        uy = s * directions[p, 0] + c * directions[p, 1]
        gn = math.sqrt(gx * gx + gy * gy)
        un = math.sqrt(ux * ux + uy * uy)
        if gn > 0.5 and un > 0.0 and (gx * ux + gy * uy) > BACK_FACE * gn * un:
            cost -= math.log(rand)          # on a face turned away from its beam: no return
            continue
        e = z_hit * math.exp(-0.5 * d * d / (sigma * sigma))
        cost -= math.log(e + rand)
        w = e / (e + rand)
        J[0] = gx
        J[1] = gy
        J[2] = gx * (-s * px - c * py) + gy * (c * px - s * py)
        db = gx * (c * directions[p, 0] - s * directions[p, 1]) \
            + gy * (s * directions[p, 0] + c * directions[p, 1])
        for m in range(3):
            g[m] += w * d * J[m]
            B[m] += w * J[m] * db
            for n in range(3):
                H[m, n] += w * J[m] * J[n]
        R[0] += w * db * db
        R[1] += w * d * db
        sw += w
        swd2 += w * d * d
        if abs(d) < near:
            inliers += 1
    return H, g, B, R, sw, swd2, cost, inliers


@dc.dataclass(frozen=True)
class Refined:
    """The refined match: ``pose``, the fit's normal matrix ``information`` (Σ w JᵀJ, w the
    points' inlier weights), the residuals' weighted variance [m²] (a range bias fitted out
    with the pose), ``bias_sensitivity`` ∂pose/∂b (a range bias b moves the matched pose by
    it), the robust ``cost`` (−Σ log p), and ``inliers`` (points within 2σ_hit of the
    field's surface) of ``points``."""

    pose: np.ndarray
    information: np.ndarray
    residual_variance: float
    bias_sensitivity: np.ndarray
    cost: float
    inliers: int
    points: int
    iterations: int


def refine(field: LikelihoodField, points, directions, pose, *, sigma: float | None = None,
           iterations: int = 12) -> Refined:
    """The pose that minimises the scan's robust cost −Σ log(z_hit·exp(−d²/2σ²) + z_rand/
    max_range) on the bilinear signed distance d, by Gauss–Newton with the inlier weights
    of the likelihood field (iteratively reweighted), from ``pose``; each step is taken only
    where it lowers the cost (halved until it does). σ is ``sigma``, by default the field's
    σ_hit (the inliers are counted within 2σ_hit whatever ``sigma``)."""
    sigma = field.sigma if sigma is None else sigma
    points = np.ascontiguousarray(points, float).reshape(-1, 2)
    directions = np.ascontiguousarray(directions, float).reshape(-1, 2)
    rand = field.z_rand / field.max_range
    args = (field.signed_distance, field.origin[0], field.origin[1], field.resolution, points,
            directions)
    x = np.asarray(pose, float).copy()
    near = 2.0 * field.sigma
    H, g, B, R, sw, swd2, cost, inliers = _normal_equations(*args, *x, sigma, field.z_hit, rand,
                                                            near)
    done = 0
    for done in range(1, iterations + 1):
        damped = H + np.diag(1e-9 + 1e-6 * np.diag(H))
        try:
            step = -np.linalg.solve(damped, g)
        except np.linalg.LinAlgError:
            break
        for _ in range(6):
            trial = x + step
            out = _normal_equations(*args, *trial, sigma, field.z_hit, rand, near)
            if out[6] <= cost:
                break
            step *= 0.5
        else:
            break
        x = trial
        H, g, B, R, sw, swd2, cost, inliers = out
        if abs(step[0]) + abs(step[1]) < 1e-5 and abs(step[2]) < 1e-6:
            break
    x[2] = math.atan2(math.sin(x[2]), math.cos(x[2]))
    try:
        sensitivity = -np.linalg.solve(H + np.diag(1e-9 + 1e-6 * np.diag(H)), B)
    except np.linalg.LinAlgError:
        sensitivity = np.zeros(3)
    # The residuals' variance with a range bias fitted out too: the scanner's systematic bias
    # (which the filter takes through the sensitivity) spreads the residuals by itself, and
    # is not the match's random error. The least squares in (pose, b) with these weights
    # lowers Σ w d² by vᵀ M⁻¹ v, M = [[H, B], [Bᵀ, Σ w (∂d/∂b)²]], v = (g, Σ w d ∂d/∂b).
    M = np.empty((4, 4))
    M[:3, :3], M[:3, 3], M[3, :3], M[3, 3] = H, B, B, R[0]
    v = np.append(g, R[1])
    try:
        explained = float(v @ np.linalg.solve(M + np.diag(1e-9 + 1e-9 * np.diag(M)), v))
    except np.linalg.LinAlgError:
        explained = 0.0
    variance = max(swd2 - explained, 0.0) / sw if sw > 0 else math.inf
    return Refined(pose=x, information=H, residual_variance=variance,
                   bias_sensitivity=sensitivity, cost=float(cost), inliers=int(inliers),
                   points=len(points), iterations=done)


def inliers_at(field: LikelihoodField, points, directions, pose) -> int:
    """How many of ``points`` lie within 2σ_hit of the field's surface with the robot at
    ``pose`` (the score :func:`refine` counts, without refining)."""
    points = np.ascontiguousarray(points, float).reshape(-1, 2)
    directions = np.ascontiguousarray(directions, float).reshape(-1, 2)
    x = np.asarray(pose, float)
    out = _normal_equations(field.signed_distance, field.origin[0], field.origin[1],
                            field.resolution, points, directions, x[0], x[1], x[2],
                            field.sigma, field.z_hit, field.z_rand / field.max_range,
                            2.0 * field.sigma)
    return int(out[7])


@njit(cache=True)
def _short_returns(sd, ox, oy, res, points, rays, sensor, x, y, th, inlier, out):
    c, s = math.cos(th), math.sin(th)
    sx, sy = x + c * sensor[0] - s * sensor[1], y + s * sensor[0] + c * sensor[1]
    for p in range(points.shape[0]):
        px = x + c * points[p, 0] - s * points[p, 1]
        py = y + s * points[p, 0] + c * points[p, 1]
        d, _, _, on_map = _bilinear(sd, ox, oy, res, px, py)
        out[p] = False
        if d <= inlier or not on_map:
            continue                       # on a wall (the map explains it), or off the map
        ux = c * rays[p, 0] - s * rays[p, 1]
        uy = s * rays[p, 0] + c * rays[p, 1]
        r = (px - sx) * ux + (py - sy) * uy           # its range along the beam
        t = 0.0
        for _ in range(256):                          # sphere tracing, the sensor outward
            d, _, _, on_map = _bilinear(sd, ox, oy, res, sx + t * ux, sy + t * uy)
            if d <= inlier or t >= r - inlier or not on_map:
                break
            t += max(d - inlier, 0.5 * res)
        out[p] = t >= r - inlier


def short_returns(field: LikelihoodField, points, directions, pose, sensor_B) -> np.ndarray:
    """Which of ``points`` (robot frame, with the robot at ``pose``) are short returns: off
    the map's walls, their beam's way from the sensor (at ``sensor_B`` (x, y) on the robot)
    free on the map up to them — something the map does not hold in front of what it does,
    as a person (AMCL's beam model: z_short). A return whose beam crossed a wall to reach it
    is not one: the robot is not where the pose says."""
    points = np.ascontiguousarray(points, float).reshape(-1, 2)
    rays = np.ascontiguousarray(unit_rays(directions))
    out = np.zeros(len(points), bool)
    x = np.asarray(pose, float)
    _short_returns(field.signed_distance, field.origin[0], field.origin[1], field.resolution,
                   points, rays, np.asarray(sensor_B, float)[:2].copy(), x[0], x[1], x[2],
                   2.0 * field.sigma, out)
    return out


#: The variance of a direction the match says nothing about [m², rad²]: a 100 m σ.
UNCONSTRAINED = 1e4
#: A direction is flat when the window's surface spreads along it at least this share of a
#: uniform spread over the whole window: the scan fits as well at the window's edge.
FLAT_SHARE = 0.5


def match_covariance(refined: Refined, surface_cov, *, correlation: float,
                     noise_floor: float, window=None, floor=None) -> np.ndarray:
    """The matched pose's covariance from the cost surface: along the directions the fit's
    curvature constrains, its inverse (σ_r² (Σ w JᵀJ)⁻¹, σ_r² the residuals' variance, at
    least ``noise_floor``², times ``correlation``), and where the window surface
    (``surface_cov``) falls off faster, its own spread — direction by direction. A direction
    the surface leaves flat to the ``window``'s edges (its half sizes x, y, θ: a corridor's
    axis) is not measured at all: its variance is UNCONSTRAINED, not the window's — a match
    that fits as well anywhere along a corridor would otherwise hand the filter its own
    prior as a measurement, and the filter's covariance, which sizes the next window, would
    shrink on nothing. ``floor`` (x, y, θ standard deviations) is added to every direction:
    the errors the fit's curvature does not hold. (A window with a second mode:
    :func:`ambiguous_directions`.)"""
    variance = max(refined.residual_variance, noise_floor ** 2) * correlation
    info = 0.5 * (refined.information + refined.information.T) / variance
    surface_cov = 0.5 * (np.asarray(surface_cov, float) + np.asarray(surface_cov, float).T)
    uniform = None if window is None else np.diag(np.asarray(window, float) ** 2 / 3.0)
    # In the eigenbasis of the information (the fit's own directions, m and rad), the smaller
    # of 1/λ and the surface's variance along each direction.
    lam, V = np.linalg.eigh(info)
    out = np.zeros((3, 3))
    flat = []
    for k in range(3):
        v = V[:, k]
        along = float(v @ surface_cov @ v)
        # (an information so small that its inverse overflows measures nothing either)
        fit = 1.0 / lam[k] if lam[k] > 1e-300 else math.inf
        chosen = min(fit, along)
        if uniform is not None and along >= FLAT_SHARE * float(v @ uniform @ v) \
                and chosen >= 0.25 * along:
            flat.append(surface_cov @ v)
        out += chosen * np.outer(v, v)
    # A flat direction as the window's surface spreads along it (a corridor's axis, in m),
    # not as the fit's eigenvector, which mixes in a little of the directions it measures
    # (m and rad): 1 m along the axis leaked into the heading the match claimed to 0.3 mrad.
    # Unconstrained in the covariance, the match measures what does not change along it.
    if flat:
        U = np.linalg.qr(np.column_stack(flat))[0]
        out += UNCONSTRAINED * (U @ U.T)
    if floor is not None:
        out += np.diag(np.square(np.asarray(floor, float)))
    return 0.5 * (out + out.T)


def measured_only(vector, covariance) -> np.ndarray:
    """``vector`` (3,) without its components along the directions ``covariance`` leaves
    unconstrained: the fit's sensitivity to a range bias is ill-determined where the fit's
    curvature is nearly zero (a corridor's axis), and would move a pose along it by metres."""
    keep = _directions(covariance)[0]
    return keep @ (keep.T @ np.asarray(vector, float))


def constrained(covariance, *, position: float, heading: float) -> bool:
    """Whether ``covariance`` (x, y, θ) is within ``position`` [m] and ``heading`` [rad] (1σ)
    in every direction of the plane and in heading."""
    c = np.asarray(covariance, float)
    return bool(np.max(np.linalg.eigvalsh(0.5 * (c[:2, :2] + c[:2, :2].T))) <= position ** 2
                and c[2, 2] <= heading ** 2)


# ---------------------------------------------------------------------------
# The global search: branch and bound


def pooled_tables(score: np.ndarray, low: float, levels: int):
    """Max-pooled tables for branch and bound (Cartographer's precomputation grids): level h
    holds, at each cell, the best score of the 2ʰ × 2ʰ cells from it up and to the right; the
    map is padded by 2^levels cells of ``low`` each side. Returns (tables (levels + 1, ny +
    2P, nx + 2P) float32, P)."""
    P = 1 << levels
    ny, nx = score.shape
    base = np.full((ny + 2 * P, nx + 2 * P), low, np.float32)
    base[P:P + ny, P:P + nx] = score
    tables = np.empty((levels + 1,) + base.shape, np.float32)
    tables[0] = base
    for h in range(1, levels + 1):
        w = 1 << (h - 1)
        prev = tables[h - 1]
        t = prev.copy()
        t[:-w, :] = np.maximum(prev[:-w, :], prev[w:, :])
        t2 = t.copy()
        t2[:, :-w] = np.maximum(t[:, :-w], t[:, w:])
        tables[h] = t2
    return tables, P


@njit(cache=True)
def _score_cells(table, low, ci, cj, a, b):
    ny, nx = table.shape
    total = 0.0
    for p in range(ci.shape[0]):
        i = ci[p] + b
        j = cj[p] + a
        if 0 <= i < ny and 0 <= j < nx:
            total += table[i, j]
        else:
            total += low
    return total


@njit(cache=True)
def _score_faced(table, normals, low, ci, cj, ux, uy, a, b):
    # a leaf's exact score: as _score_cells, a point on a face turned away from its beam low
    ny, nx = table.shape
    total = 0.0
    for p in range(ci.shape[0]):
        i = ci[p] + b
        j = cj[p] + a
        if 0 <= i < ny and 0 <= j < nx and \
                normals[i, j, 0] * ux[p] + normals[i, j, 1] * uy[p] <= BACK_FACE:
            total += table[i, j]
        else:
            total += low
    return total


@njit(cache=True)
def _branch_and_bound(tables, normals, low, cells_i, cells_j, rays_x, rays_y, n_a, n_b, levels,
                      min_score, exclude_k, exclude_a, exclude_b, exclude_cells, exclude_thetas,
                      n_theta):
    # Depth-first branch and bound over (θ index, a, b) at the top level's 2^levels blocks;
    # children of a block are its four quarters one level down, pushed so that the best is
    # taken first. Returns (score, k, a, b) of the best leaf, or (min_score, −1, 0, 0).
    best = min_score
    best_k, best_a, best_b = -1, 0, 0
    top = 1 << levels
    cap = 64 + n_theta * ((n_a // top) + 2) * ((n_b // top) + 2) + 4 * levels * 64
    st_s = np.empty(cap * 4)
    st_k = np.empty(cap * 4, np.int64)
    st_a = np.empty(cap * 4, np.int64)
    st_b = np.empty(cap * 4, np.int64)
    st_h = np.empty(cap * 4, np.int64)
    n = 0
    # the top level's blocks, all of them, in ascending order of their bound
    count = 0
    for k in range(n_theta):
        for a0 in range(0, n_a, top):
            for b0 in range(0, n_b, top):
                count += 1
    sc = np.empty(count)
    kk = np.empty(count, np.int64)
    aa = np.empty(count, np.int64)
    bb = np.empty(count, np.int64)
    m = 0
    for k in range(n_theta):
        for a0 in range(0, n_a, top):
            for b0 in range(0, n_b, top):
                sc[m] = _score_cells(tables[levels], low, cells_i[k], cells_j[k], a0, b0)
                kk[m] = k
                aa[m] = a0
                bb[m] = b0
                m += 1
    order = np.argsort(sc)
    if count > st_s.shape[0]:
        st_s = np.empty(count + cap * 4)
        st_k = np.empty(count + cap * 4, np.int64)
        st_a = np.empty(count + cap * 4, np.int64)
        st_b = np.empty(count + cap * 4, np.int64)
        st_h = np.empty(count + cap * 4, np.int64)
    for q in range(count):
        r = order[q]
        st_s[n] = sc[r]
        st_k[n] = kk[r]
        st_a[n] = aa[r]
        st_b[n] = bb[r]
        st_h[n] = levels
        n += 1
    cs = np.empty(4)
    ca = np.empty(4, np.int64)
    cb = np.empty(4, np.int64)
    while n > 0:
        n -= 1
        s, k, a, b, h = st_s[n], st_k[n], st_a[n], st_b[n], st_h[n]
        if s <= best:
            continue
        if exclude_k >= 0:
            # a block wholly inside the excluded neighbourhood of the first mode is skipped
            size = 1 << h
            dk = abs(k - exclude_k)
            dk = min(dk, n_theta - dk)
            if dk <= exclude_thetas and a >= exclude_a - exclude_cells and \
                    a + size - 1 <= exclude_a + exclude_cells and \
                    b >= exclude_b - exclude_cells and b + size - 1 <= exclude_b + exclude_cells:
                continue
        if h == 0:
            if a < n_a and b < n_b:
                best, best_k, best_a, best_b = s, k, a, b
            continue
        half = 1 << (h - 1)
        c = 0
        for da in (0, half):
            for db in (0, half):
                if a + da < n_a and b + db < n_b:
                    if h - 1 == 0:                  # (a leaf: its exact score)
                        cs[c] = _score_faced(tables[0], normals, low, cells_i[k], cells_j[k],
                                             rays_x[k], rays_y[k], a + da, b + db)
                    else:
                        cs[c] = _score_cells(tables[h - 1], low, cells_i[k], cells_j[k],
                                             a + da, b + db)
                    ca[c] = a + da
                    cb[c] = b + db
                    c += 1
        # ascending: the best child ends on top of the stack
        for u in range(c):
            for w in range(u + 1, c):
                if cs[w] < cs[u]:
                    cs[u], cs[w] = cs[w], cs[u]
                    ca[u], ca[w] = ca[w], ca[u]
                    cb[u], cb[w] = cb[w], cb[u]
        if n + c > st_s.shape[0]:
            grow = st_s.shape[0] * 2 + c
            st_s2 = np.empty(grow)
            st_k2 = np.empty(grow, np.int64)
            st_a2 = np.empty(grow, np.int64)
            st_b2 = np.empty(grow, np.int64)
            st_h2 = np.empty(grow, np.int64)
            st_s2[:n] = st_s[:n]
            st_k2[:n] = st_k[:n]
            st_a2[:n] = st_a[:n]
            st_b2[:n] = st_b[:n]
            st_h2[:n] = st_h[:n]
            st_s, st_k, st_a, st_b, st_h = st_s2, st_k2, st_a2, st_b2, st_h2
        for u in range(c):
            st_s[n] = cs[u]
            st_k[n] = k
            st_a[n] = ca[u]
            st_b[n] = cb[u]
            st_h[n] = h - 1
            n += 1
    return best, best_k, best_a, best_b


@dc.dataclass(frozen=True)
class GlobalMatch:
    """The best pose of a scan over the whole map (``pose``, ``score``), and the best pose of
    the second mode, away from the first (``second_pose``, ``second_score``; −inf if none)."""

    pose: np.ndarray
    score: float
    second_pose: np.ndarray
    second_score: float


@dc.dataclass
class GlobalSearch:
    """The pooled tables of one map for :func:`match_global` (made once, on first use)."""

    field: LikelihoodField
    levels: int = 6
    tables: np.ndarray | None = None
    normals: np.ndarray | None = None       # the field's, padded as the tables are
    pad: int = 0

    def prepared(self) -> "GlobalSearch":
        if self.tables is None:
            self.tables, self.pad = pooled_tables(self.field.score, self.field.low, self.levels)
            P = self.pad
            ny, nx = self.field.shape
            self.normals = np.zeros((ny + 2 * P, nx + 2 * P, 2))
            self.normals[P:P + ny, P:P + nx] = self.field.normals
        return self


def _global_problem(search: GlobalSearch, points, rays, theta_step):
    """The branch and bound's arguments for ``points`` over the whole map, its headings."""
    search.prepared()
    field = search.field
    points = np.ascontiguousarray(points, float).reshape(-1, 2)
    rays = np.zeros_like(points) if rays is None else unit_rays(rays)
    res = field.resolution
    step = angular_step(res, points) if theta_step is None else theta_step
    n_theta = int(math.ceil(2 * math.pi / step))
    thetas = np.arange(n_theta) * (2 * math.pi / n_theta)
    ny, nx = field.shape
    P = search.pad
    # Each point's cell at each heading for the translation of cell (0, 0)'s corner: a
    # translation by (a, b) cells adds (b, a) to it (in the padded tables' indices).
    c, s = np.cos(thetas)[:, None], np.sin(thetas)[:, None]
    qx = c * points[None, :, 0] - s * points[None, :, 1]
    qy = s * points[None, :, 0] + c * points[None, :, 1]
    cells_j = (np.floor(qx / res + 0.5).astype(np.int64) + P)
    cells_i = (np.floor(qy / res + 0.5).astype(np.int64) + P)
    rays_x = np.ascontiguousarray(c * rays[None, :, 0] - s * rays[None, :, 1])
    rays_y = np.ascontiguousarray(s * rays[None, :, 0] + c * rays[None, :, 1])
    args = (search.tables, search.normals, np.float32(field.low), cells_i, cells_j, rays_x,
            rays_y, nx, ny, search.levels)
    return args, thetas


def _global_pose(field, thetas, k, a, b) -> np.ndarray:
    # the robot at the centre of cell (b, a)
    res = field.resolution
    return np.array([field.origin[0] + (a + 0.5) * res, field.origin[1] + (b + 0.5) * res,
                     math.atan2(math.sin(thetas[k]), math.cos(thetas[k]))])


def _exclusion(field, n_theta: int, exclude: float, exclude_angle: float) -> tuple[int, int]:
    """A neighbourhood of ``exclude`` [m] and ``exclude_angle`` [rad] in the branch and
    bound's cells and heading steps."""
    return (int(math.ceil(exclude / field.resolution)),
            int(math.ceil(exclude_angle / (2 * math.pi / n_theta))))


def match_global(search: GlobalSearch, points, *, theta_step: float | None = None,
                 exclude: float = 1.0, exclude_angle: float = math.radians(30.0),
                 min_score: float = -math.inf, rays=None) -> GlobalMatch:
    """The scan's best pose over every cell of the map and every heading, by branch and
    bound (exact on the cell grid), then its best pose at least ``exclude`` [m] or
    ``exclude_angle`` [rad] away (the second mode). With the beams' directions ``rays``
    (k, 2), a point on a face turned away from its beam scores low (as in
    :func:`match_window`)."""
    field = search.field
    args, thetas = _global_problem(search, points, rays, theta_step)
    n_theta = len(thetas)
    best, k, a, b = _branch_and_bound(*args, min_score, -1, 0, 0, 0, 0, n_theta)

    def pose_of(k, a, b):
        return _global_pose(field, thetas, k, a, b)

    if k < 0:
        nothing = np.full(3, np.nan)
        return GlobalMatch(nothing, -math.inf, nothing, -math.inf)
    first = pose_of(k, a, b)
    cells, turns = _exclusion(field, n_theta, exclude, exclude_angle)
    second, k2, a2, b2 = _branch_and_bound(*args, min_score, k, a, b, cells, turns, n_theta)
    return GlobalMatch(pose=first, score=float(best),
                       second_pose=pose_of(k2, a2, b2) if k2 >= 0 else np.full(3, np.nan),
                       second_score=float(second) if k2 >= 0 else -math.inf)


def better_elsewhere(search: GlobalSearch, points, pose, *, min_score: float,
                     exclude: float = 1.0, exclude_angle: float = math.radians(20.0),
                     theta_step: float | None = None, rays=None):
    """The best pose of the whole map for the scan that scores above ``min_score`` and lies
    more than ``exclude`` [m] (in x or y) or ``exclude_angle`` [rad] from ``pose``: (pose,
    score), or None where there is none. One branch and bound whose bound starts at
    ``min_score``, so that it prunes nearly everything where ``pose`` is the place (the check
    of a start told)."""
    field = search.field
    args, thetas = _global_problem(search, points, rays, theta_step)
    n_theta = len(thetas)
    res = field.resolution
    a = int(math.floor((pose[0] - field.origin[0]) / res))
    b = int(math.floor((pose[1] - field.origin[1]) / res))
    k = int(round(float(pose[2]) % (2 * math.pi) / (2 * math.pi / n_theta))) % n_theta
    cells, turns = _exclusion(field, n_theta, exclude, exclude_angle)
    score, k2, a2, b2 = _branch_and_bound(*args, min_score, k, a, b, cells, turns, n_theta)
    if k2 < 0:
        return None
    return _global_pose(field, thetas, k2, a2, b2), float(score)
