"""The EKF's math (§3) as plain numpy functions: odometry predict, corrections, gating.

State x = (x, y, θ) of the robot's base, optionally augmented (``len(x) ==
STATE_SIZE``) with the errors that persist over a run and that a white-noise Q
and R cannot model: the relative errors (e_R, e_L) of the wheel radii and e_b of
the wheel base (Borenstein's UMBmark errors), and the laser's systematic range
error b (the LMS's ±15 mm). They are random constants the filter estimates
along with the pose; odometry then integrates R(1 + e_R), R(1 + e_L) and
L(1 + e_b), and a laser range predicts r + b. Odometry (the wheel speeds) is the
predict step's input (docs/paper.md: §3, and the eq. 11/12 erratum):

    (2)  Δs = R (ω_R + ω_L) Δt / 2,  Δθ = R (ω_R − ω_L) Δt / L
         x⁺ = x + Δs cos(θ + Δθ/2),  y⁺ = y + Δs sin(θ + Δθ/2),  θ⁺ = θ + Δθ
    (5)  x̂⁻ = f(x̂, u)
    (6)  P⁻ = A P Aᵀ + W Q Wᵀ,  A = ∂f/∂x,  W = ∂f/∂(ω_R, ω_L)
    (7)  Q = diag(δ ω_R², δ ω_L²)

The corrections — compass θ, laser landmark range and bearing (r, ψ), camera
bearing φ — use eq. 8–10 with the Joseph form of eq. 10, a χ² gate on the
normalised innovation squared (NIS), and angles wrapped in the state and in
the innovations. A measurement of an earlier time (a laser landmark's beams, a
frame's transmission before the filter sees them) is predicted from the estimate
moved back (:func:`pose_back`) and fused with the process noise since then
(:func:`lag_predict`, :func:`delayed_gated_update`, :func:`lag_correct`).
"""

import math
from statistics import NormalDist

import numpy as np
from numba import njit

from mssr_drake.kinematics import odometry_arc
from mssr_drake.numeric import ARRAY, FLOAT
from mssr_drake.numeric import wrap_angle as wrap  # (−π, π]


def chi2_gate(probability: float, dof: int) -> float:
    """The χ² quantile of ``probability`` for 1, 2 or 3 degrees of freedom (closed forms; for 3
    the CDF erf(√(x/2)) − √(2x/π)·e^(−x/2) inverted by bisection)."""
    if not 0 < probability < 1:
        raise ValueError(f"gate probability must be in (0, 1), not {probability}")
    if dof == 1:
        return NormalDist().inv_cdf((1 + probability) / 2) ** 2
    if dof == 2:
        return -2.0 * math.log(1 - probability)
    if dof == 3:
        lo, hi = 0.0, 200.0
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            cdf = math.erf(math.sqrt(mid / 2)) - math.sqrt(2 * mid / math.pi) * math.exp(-mid / 2)
            lo, hi = (mid, hi) if cdf < probability else (lo, mid)
        return 0.5 * (lo + hi)
    raise ValueError(f"chi2_gate: {dof} degrees of freedom not supported")


#: The augmented state's layout: the pose, then the run's systematic errors.
RIGHT_RADIUS_ERROR, LEFT_RADIUS_ERROR, WHEEL_BASE_ERROR, RANGE_BIAS = 3, 4, 5, 6
STATE_SIZE = 7
ODOMETRY_ERRORS = slice(3, 6)


def _arc(pose, e_R, e_L, e_b, omega_R, omega_L, dt, R, L):
    """Eq. 2 (:func:`~mssr_drake.kinematics.odometry_arc`) on wheels R(1 + e_R), R(1 + e_L)
    and base L(1 + e_b); returns (pose⁺, (Δs, Δθ, cos, sin of the mid heading, R_R, R_L,
    L_b)) for the Jacobians."""
    R_R, R_L, L_b = R * (1 + e_R), R * (1 + e_L), L * (1 + e_b)
    moved, terms = odometry_arc(pose, omega_R, omega_L, dt, R_R, R_L, L_b)
    return moved, (*terms, R_R, R_L, L_b)


def _odometry_terms(xs, omega_R, omega_L, dt, R, L):
    """Eq. 2 and its partial derivatives in Python floats (``xs``: the state as a list).

    Returns (pose⁺ (3 floats), the pose rows of A's columns θ, e_R, e_L, e_b as a 3×4
    nested list, W's 3×2 rows)."""
    e_R, e_L, e_b = (xs[3], xs[4], xs[5]) if len(xs) >= 6 else (0.0, 0.0, 0.0)
    pose, (ds, dth, c, s, R_R, R_L, L_b) = _arc(xs[:3], e_R, e_L, e_b, omega_R, omega_L,
                                                dt, R, L)
    # ∂(x, y, θ)⁺/∂p for a parameter p with ∂Δs/∂p = g and ∂Δθ/∂p = h is
    # (g c − Δs s h/2, g s + Δs c h/2, h).
    gR, hR, gL, hL = dt * R_R / 2, dt * R_R / L_b, dt * R_L / 2, -dt * R_L / L_b
    k = ds / 2
    W3 = ((gR * c - k * s * hR, gL * c - k * s * hL),
          (gR * s + k * c * hR, gL * s + k * c * hL),
          (hR, hL))
    # the errors' columns: g, h of e_R and e_L are ω·(those of ω) / (1 + e); e_b's h = −Δθ/(1 + e_b)
    fR, fL, hb = omega_R / (1 + e_R), omega_L / (1 + e_L), -dth / (1 + e_b)
    A3 = ((-ds * s, W3[0][0] * fR, W3[0][1] * fL, -k * s * hb),
          (ds * c, W3[1][0] * fR, W3[1][1] * fL, k * c * hb),
          (1.0, W3[2][0] * fR, W3[2][1] * fL, hb))
    return pose, A3, W3


def _transition(xs, A3) -> np.ndarray:
    """A = ∂f/∂x (n × n) from the pose rows of :func:`_odometry_terms`."""
    n = len(xs)
    A = np.eye(n)
    if n == 3:
        A[:2, 2] = A3[0][0], A3[1][0]
    else:
        A[:3, 2:6] = A3
    return A


def odometry_predict(x, omega_R, omega_L, dt, R, L):
    """Eq. 2: the pose after Δt at wheel speeds (ω_R, ω_L), with A = ∂f/∂x and W = ∂f/∂ω.

    For an augmented ``x`` the wheels are R(1 + e_R), R(1 + e_L) and L(1 + e_b)
    with the state's errors, the errors are constant, and A has their columns.
    (Scalar arithmetic in Python floats: this is the filter's hot path.)
    """
    x = np.asarray(x, float)
    n = len(x)
    if n not in (3, 6, STATE_SIZE):
        raise ValueError(f"odometry_predict: a state of 3, 6 or {STATE_SIZE} entries, not {n}")
    xs = x.tolist()
    pose, A3, W3 = _odometry_terms(xs, float(omega_R), float(omega_L), dt, R, L)
    x_next = np.array([*pose, *xs[3:]])
    W = np.array([*W3, *([(0.0, 0.0)] * (n - 3))])
    return x_next, _transition(xs, A3), W


def odometry_pose(pose, x, omega_R, omega_L, dt, R, L):
    """Eq. 2 for the pose alone: ``pose`` (x, y, θ) after Δt, with the wheels corrected by
    the odometry errors of the estimate ``x`` when it is augmented (no Jacobians)."""
    errors = x[3:6].tolist() if len(x) >= 6 else (0.0, 0.0, 0.0)
    moved, _ = _arc(np.asarray(pose, float).tolist(), *errors, float(omega_R), float(omega_L),
                    dt, R, L)
    return np.array(moved)


def predict(x, P, omega_R, omega_L, dt, *, R, L, delta, q_floor=0.0, error_walk=0.0):
    """Eq. 5–7. ``q_floor`` [(rad/s)²] keeps Q positive when the wheels stand still;
    ``error_walk`` [1/√s] (a scalar, or one per odometry error) lets an augmented state's
    odometry errors drift as a random walk. (One compiled step: :func:`process_model` and
    :func:`propagate` together.)"""
    x_next, P_next, _, _ = predict_terms(x, P, omega_R, omega_L, dt, R=R, L=L, delta=delta,
                                         q_floor=q_floor, error_walk=error_walk)
    return x_next, P_next


def predict_terms(x, P, omega_R, omega_L, dt, *, R, L, delta, q_floor=0.0, error_walk=0.0):
    """:func:`predict`, with the step's A and process noise (:func:`process_model`'s) too:
    x⁺, P⁺, A, Q in one compiled step."""
    x = _checked_state(x, "predict")
    return _predict_kernel(x, np.asarray(P, float), float(omega_R), float(omega_L), dt, R, L,
                           delta, q_floor, *_walk(error_walk), True)


def propagate(P, A, Q):
    """Eq. 6: A P Aᵀ + Q, kept symmetric."""
    return _propagate_kernel(np.asarray(P, float), np.asarray(A, float), np.asarray(Q, float))


def process_model(x, omega_R, omega_L, dt, *, R, L, delta, q_floor=0.0, error_walk=0.0):
    """One predict step's parts (eq. 5–7, as :func:`predict`): x⁺ = f(x, u), A = ∂f/∂x and
    the process noise W Q Wᵀ (with the errors' random walk) as an n × n array."""
    x = _checked_state(x, "predict")
    x_next, _, A, Q = _predict_kernel(x, np.zeros((0, 0)), float(omega_R), float(omega_L), dt,
                                      R, L, delta, q_floor, *_walk(error_walk), False)
    return x_next, A, Q


def _checked_state(x, who):
    """``x`` as a float array, refused unless a pose (3) or an augmented state (6, 7)."""
    x = np.asarray(x, float)
    if len(x) not in (3, 6, STATE_SIZE):
        raise ValueError(f"{who}: a state of 3, 6 or {STATE_SIZE} entries, not {len(x)}")
    return x


def _walk(error_walk):
    """The odometry errors' random walk as three floats (a scalar is the same for all)."""
    if isinstance(error_walk, (int, float)):
        return float(error_walk), float(error_walk), float(error_walk)
    if type(error_walk) is tuple and len(error_walk) == 3 \
            and all(type(w) is float for w in error_walk):
        return error_walk                           # (the filter's own, made once)
    w = np.broadcast_to(np.asarray(error_walk, float), (3,)).tolist()
    return w[0], w[1], w[2]


_PI, _TWO_PI = math.pi, 2.0 * math.pi


@njit(cache=True)
def _wrap_kernel(angle):
    """:func:`~mssr_drake.numeric.wrap_angle` compiled: π − ((π − angle) mod 2π)."""
    return _PI - (_PI - angle) % _TWO_PI


@njit(cache=True)
def _predict_kernel(x, P, omega_R, omega_L, dt, R, L, delta, q_floor, walk_R, walk_L, walk_b,
                    with_covariance):
    """Eq. 2, 5–7 in one compiled step, term for term as :func:`_odometry_terms` (the same
    floating-point operations in the same order): x⁺, P⁺ (if ``with_covariance``), A and the
    process noise W Q Wᵀ with the errors' walk on their diagonal."""
    n = x.shape[0]
    e_R, e_L, e_b = (x[3], x[4], x[5]) if n >= 6 else (0.0, 0.0, 0.0)
    R_R, R_L, L_b = R * (1 + e_R), R * (1 + e_L), L * (1 + e_b)
    ds_R, ds_L = dt * R_R * omega_R, dt * R_L * omega_L
    ds = (ds_R + ds_L) / 2
    dth = (ds_R - ds_L) / L_b
    mid = x[2] + dth / 2
    c, s = math.cos(mid), math.sin(mid)
    gR, hR, gL, hL = dt * R_R / 2, dt * R_R / L_b, dt * R_L / 2, -dt * R_L / L_b
    k = ds / 2
    W = np.empty((3, 2))
    W[0, 0], W[0, 1] = gR * c - k * s * hR, gL * c - k * s * hL
    W[1, 0], W[1, 1] = gR * s + k * c * hR, gL * s + k * c * hL
    W[2, 0], W[2, 1] = hR, hL
    A = np.eye(n)
    A[0, 2], A[1, 2] = -ds * s, ds * c
    if n >= 6:
        fR, fL, hb = omega_R / (1 + e_R), omega_L / (1 + e_L), -dth / (1 + e_b)
        for i in range(3):
            A[i, 3], A[i, 4] = W[i, 0] * fR, W[i, 1] * fL
        A[0, 5], A[1, 5], A[2, 5] = -k * s * hb, k * c * hb, hb
    qR, qL = delta * omega_R * omega_R + q_floor, delta * omega_L * omega_L + q_floor
    Q = np.zeros((n, n))
    for i in range(3):
        Wi0, Wi1 = W[i, 0] * qR, W[i, 1] * qL
        for j in range(3):
            Q[i, j] = Wi0 * W[j, 0] + Wi1 * W[j, 1]
    if n >= 6:
        Q[3, 3], Q[4, 4], Q[5, 5] = walk_R * walk_R * dt, walk_L * walk_L * dt, \
            walk_b * walk_b * dt
    x_next = x.copy()
    x_next[0], x_next[1], x_next[2] = x[0] + ds * c, x[1] + ds * s, _wrap_kernel(x[2] + dth)
    P_next = _propagate_kernel(P, A, Q) if with_covariance else P
    return x_next, P_next, A, Q


@njit(cache=True)
def _propagate_kernel(P, A, Q):
    n = P.shape[0]
    M = _matmul_transposed(_matmul(A, P), A)
    for i in range(n):
        for j in range(n):
            M[i, j] += Q[i, j]
    out = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            out[i, j] = (M[i, j] + M[j, i]) * 0.5
    return out


@njit(cache=True)
def _matmul(A, B):
    """A B, by loops (the sizes here are 1–7: below what BLAS is for)."""
    m, k, n = A.shape[0], A.shape[1], B.shape[1]
    out = np.zeros((m, n))
    for i in range(m):
        for p in range(k):
            a = A[i, p]
            for j in range(n):
                out[i, j] += a * B[p, j]
    return out


@njit(cache=True)
def _matmul_transposed(A, B):
    """A Bᵀ (by :func:`_matmul`'s loops: the same sums in the same order)."""
    return _matmul(A, B.T)


def pose_back(x, odometry_now, odometry_then):
    """The estimate ``x`` taken back to an earlier time: moved back by the odometry's own
    motion between then and now (``odometry_*``: dead-reckoned poses), the motion
    expressed in the robot's frame. Returns (x_then, J = ∂x_then/∂x).

    A measurement taken then is predicted from x_then, so the corrections the filter
    made since (to then and now alike) count, and none is applied twice.
    """
    x = np.asarray(x, float)
    c0, s0 = math.cos(odometry_now[2]), math.sin(odometry_now[2])
    dx, dy = odometry_now[0] - odometry_then[0], odometry_now[1] - odometry_then[1]
    bx, by = c0 * dx + s0 * dy, -s0 * dx + c0 * dy        # the motion in the robot's frame
    c, s = math.cos(x[2]), math.sin(x[2])
    x_then = x.copy()
    x_then[0] = x[0] - (c * bx - s * by)
    x_then[1] = x[1] - (s * bx + c * by)
    x_then[2] = wrap(x[2] - wrap(odometry_now[2] - odometry_then[2], FLOAT), FLOAT)
    J = np.eye(len(x))
    J[0, 2] = s * bx + c * by
    J[1, 2] = -(c * bx - s * by)
    return x_then, J


def pose_forward(pose, odometry_then, odometry_now):
    """``pose`` (x, y, θ) carried on by the odometry's own motion from then to now (the motion
    in the robot's frame, as :func:`pose_back` takes it back)."""
    c0, s0 = math.cos(odometry_then[2]), math.sin(odometry_then[2])
    dx, dy = odometry_now[0] - odometry_then[0], odometry_now[1] - odometry_then[1]
    bx, by = c0 * dx + s0 * dy, -s0 * dx + c0 * dy        # the motion in the robot's frame
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return np.array([pose[0] + c * bx - s * by, pose[1] + s * bx + c * by,
                     wrap(pose[2] + wrap(odometry_now[2] - odometry_then[2], FLOAT), FLOAT)])


def pose_measurement(x, sensitivity):
    """The map match's model: the base pose, plus a range bias b of the laser times the
    match's ``sensitivity`` ∂pose/∂b (an augmented state's b); and H = ∂h/∂x."""
    H = np.zeros((3, len(x)))
    H[:, :3] = np.eye(3)
    z = np.array(x[:3], float)
    if len(x) > RANGE_BIAS:
        H[:, RANGE_BIAS] = sensitivity
        z = z + np.asarray(sensitivity, float) * x[RANGE_BIAS]
    return z, H


def lag_predict(lag, A, Q):
    """A predict step for the lag terms of the past times the filter keeps (``lag``: (k, 2,
    n, n), per time t_j the pair C_j = cov(e, w_j) and Q_j = cov(w_j), w_j the process noise
    from t_j to now as it moved the state, e the estimate's error): both go on as
    A (·) Aᵀ + Q (one compiled pass over the 2k matrices)."""
    lag = np.asarray(lag, float)
    if lag.ndim != 4 or lag.shape[1] != 2:
        return A @ lag @ A.T + Q            # (any other stack of matrices)
    return _lag_predict_kernel(lag, np.asarray(A, float), np.asarray(Q, float))


@njit(cache=True)
def _lag_predict_kernel(lag, A, Q):
    # A is the identity but for a few terms (the pose's rows): A M Aᵀ + Q by its nonzero
    # terms alone, Q first — for finite M's the product's terms, summed in another order than
    # BLAS sums them: within a few ulps of it, not to the bit (a non-finite M: NaN where the
    # full product has it, and not only there)
    k, n = lag.shape[0], A.shape[0]
    rows, cols = np.nonzero(A)
    out = np.empty(lag.shape)
    AM = np.empty((n, n))
    for j in range(k):
        for pair in range(2):
            M = lag[j, pair]
            AM[:] = 0.0
            for e in range(rows.shape[0]):
                i, p = rows[e], cols[e]
                a = A[i, p]
                for c in range(n):
                    AM[i, c] += a * M[p, c]
            o = out[j, pair]
            o[:] = Q
            for e in range(rows.shape[0]):
                i, p = rows[e], cols[e]
                a = A[i, p]
                for r in range(n):
                    o[r, i] += AM[r, p] * a
    return out


def delayed_gated_update(x, P, z, z_pred, H, J, lag, Rm, angular, gate):
    """One correction by a measurement of the state at an earlier time t (:func:`gated_update`
    for a delayed one). ``z_pred`` = h(x_t) and ``H`` = ∂h/∂x_t at the estimate taken back,
    x_t = g(x), ``J`` = ∂g/∂x; ``lag`` = (C, Q_t) of :func:`lag_predict` at t.

    The state then is the state now less the process noise w since t: e_t = J (e − w). So
    the innovation's covariance is H J (P − C − Cᵀ + Q_t) Jᵀ Hᵀ + R and its covariance with
    the state now (P − C) Jᵀ Hᵀ: a measurement of the past informs the present less than
    one of the present would (by the noise since, which it did not see). With C = Q_t = 0
    (t now) this is eq. 8–10 in Joseph form. Returns (x, P, nis, accepted, G = K H J): G
    updates the lag terms (:func:`lag_correct`)."""
    C, Q_t = lag
    nu = innovation(z, z_pred, angular)
    HJ = H @ J
    S = HJ @ (P - C - C.T + Q_t) @ HJ.T + Rm
    value = nis(nu, S)
    if not value <= gate:  # also refuses NaN
        return x, P, value, False, None
    X = (P - C) @ HJ.T                          # cov(e, ν)
    K = np.linalg.solve(S, X.T).T               # X S⁻¹ (S symmetric)
    x_new = x + K @ nu
    x_new[2] = wrap(x_new[2], FLOAT)
    # cov(e − K ν): P − K Xᵀ − X Kᵀ + K S Kᵀ (for any gain, as Joseph's form)
    KX = K @ X.T
    P_new = P - KX - KX.T + K @ S @ K.T
    return x_new, 0.5 * (P_new + P_new.T), value, True, K @ HJ


def lag_correct(lag, times, t, lag_t, G):
    """The lag terms after a correction of gain G = K H J by a measurement of time ``t``
    (``lag_t``: the terms at t): e becomes e − K ν with ν = H J (e − w_t) + v, so
    C_j −= G (C_j − cov(w_t, w_j)), and cov(w_t, w_j) is the noise since the later of
    the two times: Q_j for t_j ≥ t, Q_t before."""
    C, Q = lag[:, 0], lag[:, 1]
    shared = np.where((np.asarray(times) >= t)[:, None, None], Q, lag_t[1])
    return np.stack([C - G @ (C - shared), Q], axis=1)


def sensor_position(x, offset):
    """World position of a sensor at ``offset`` (x, y) in the base frame, and ∂/∂θ of it."""
    c, s = math.cos(x[2]), math.sin(x[2])
    p = np.array([x[0] + offset[0] * c - offset[1] * s, x[1] + offset[0] * s + offset[1] * c])
    dp_dtheta = np.array([-offset[0] * s - offset[1] * c, offset[0] * c - offset[1] * s])
    return p, dp_dtheta


def range_bearing(x, landmark, offset=(0.0, 0.0)):
    """(r, ψ) of a landmark from a sensor at ``offset`` on the base, and H = ∂(r, ψ)/∂x.
    An augmented state's range bias b adds to r (the laser's systematic error). (In Python
    floats, :func:`sensor_position` inline: the landmark updates' hot path.)"""
    n = len(x)
    x0, x1, theta = float(x[0]), float(x[1]), float(x[2])
    ox, oy = float(offset[0]), float(offset[1])
    c, s = math.cos(theta), math.sin(theta)
    dp0, dp1 = -ox * s - oy * c, ox * c - oy * s
    dx = float(landmark[0]) - (x0 + ox * c - oy * s)
    dy = float(landmark[1]) - (x1 + ox * s + oy * c)
    q = dx * dx + dy * dy
    r = math.sqrt(q)
    psi = wrap(math.atan2(dy, dx) - theta, FLOAT)
    H = np.zeros((2, n))
    # d/dθ of (dx, dy) is −dp.
    H[0, :3] = (-dx / r, -dy / r, -(dx * dp0 + dy * dp1) / r)
    H[1, :3] = (dy / q, -dx / q, (dy * dp0 - dx * dp1) / q - 1.0)
    if n > RANGE_BIAS:
        r += float(x[RANGE_BIAS])
        H[0, RANGE_BIAS] = 1.0
    return np.array([r, psi]), H


def bearing(x, landmark, offset=(0.0, 0.0)):
    """φ of a landmark from a sensor at ``offset``, and H = ∂φ/∂x (the camera's model)."""
    z, H = range_bearing(x, landmark, offset)
    return z[1:], H[1:]


def heading(x):
    """The compass model θ, and H = ∂θ/∂x."""
    H = np.zeros((1, len(x)))
    H[0, 2] = 1.0
    return np.array([x[2]]), H


def innovation(z, z_pred, angular):
    """z − h(x̂), with the angular components wrapped."""
    nu = np.asarray(z, float) - z_pred
    nu[angular] = wrap(nu[angular], ARRAY)
    return nu


def nis(nu, S):
    """The normalised innovation squared νᵀ S⁻¹ ν."""
    return float(nu @ np.linalg.solve(S, nu))


def joseph_update(x, P, nu, H, Rm, S=None):
    """Eq. 8–10 with eq. 10 in Joseph form: P = (I − KH) P (I − KH)ᵀ + K R Kᵀ."""
    if S is None:
        S = H @ P @ H.T + Rm
    K = np.linalg.solve(S, H @ P).T            # P Hᵀ S⁻¹ (S and P symmetric)
    x_new = x + K @ nu
    x_new[2] = wrap(x_new[2], FLOAT)
    I_KH = np.eye(P.shape[0]) - K @ H
    P_new = I_KH @ P @ I_KH.T + K @ Rm @ K.T
    return x_new, 0.5 * (P_new + P_new.T)


def gated_update(x, P, z, z_pred, H, Rm, angular, gate):
    """One correction if its NIS is inside the gate. Returns (x, P, nis, accepted).
    (Compiled: the innovation, its NIS and eq. 8–10 in Joseph form in one step, as
    :func:`innovation`, :func:`nis` and :func:`joseph_update` do them.)"""
    x_new, P_new, value, accepted = _gated_update_kernel(
        np.asarray(x, float), np.asarray(P, float), np.asarray(z, float).reshape(-1),
        np.asarray(z_pred, float).reshape(-1), np.asarray(H, float), np.asarray(Rm, float),
        np.asarray(angular, np.int64).reshape(-1), float(gate))
    if not accepted:
        return x, P, value, False
    return x_new, P_new, value, True


@njit(cache=True)
def _solve_kernel(S, B):
    """S⁻¹ B for a small square S, by Gaussian elimination with partial pivoting (LAPACK's
    gesv, as np.linalg.solve; the innovations' covariances here are 1–3 wide)."""
    m = S.shape[0]
    M = S.copy()
    X = B.copy()
    for col in range(m):
        pivot = col
        for r in range(col + 1, m):
            if abs(M[r, col]) > abs(M[pivot, col]):
                pivot = r
        if pivot != col:
            for j in range(m):
                M[col, j], M[pivot, j] = M[pivot, j], M[col, j]
            for j in range(X.shape[1]):
                X[col, j], X[pivot, j] = X[pivot, j], X[col, j]
        for r in range(col + 1, m):
            f = M[r, col] / M[col, col]
            for j in range(col, m):
                M[r, j] -= f * M[col, j]
            for j in range(X.shape[1]):
                X[r, j] -= f * X[col, j]
    for col in range(m - 1, -1, -1):
        for j in range(X.shape[1]):
            total = X[col, j]
            for k in range(col + 1, m):
                total -= M[col, k] * X[k, j]
            X[col, j] = total / M[col, col]
    return X


@njit(cache=True)
def _gated_update_kernel(x, P, z, z_pred, H, Rm, angular, gate):
    m, n = H.shape
    nu = z - z_pred
    for i in angular:
        nu[i] = _wrap_kernel(nu[i])
    HP = _matmul(H, P)
    S = _matmul_transposed(HP, H)
    for i in range(m):
        for j in range(m):
            S[i, j] += Rm[i, j]
    # [S⁻¹ ν | S⁻¹ H P] in one elimination
    B = np.empty((m, 1 + n))
    B[:, 0] = nu
    B[:, 1:] = HP
    Y = _solve_kernel(S, B)
    value = 0.0
    for i in range(m):
        value += nu[i] * Y[i, 0]
    if not value <= gate:                       # also refuses NaN
        return x, P, value, False
    K = Y[:, 1:].T.copy()                       # P Hᵀ S⁻¹ (S and P symmetric)
    x_new = x.copy()
    for i in range(n):
        for j in range(m):
            x_new[i] += K[i, j] * nu[j]
    x_new[2] = _wrap_kernel(x_new[2])
    I_KH = -_matmul(K, H)
    for i in range(n):
        I_KH[i, i] += 1.0
    P_new = _matmul_transposed(_matmul(I_KH, P), I_KH)
    KR = _matmul(K, Rm)
    P_new += _matmul_transposed(KR, K)
    out = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            out[i, j] = 0.5 * (P_new[i, j] + P_new[j, i])
    return x_new, out, value, True


def associate(x, P, z, landmarks, model, Rm, angular, gate):
    """Nearest neighbour inside the gate: the landmark index whose prediction has the smallest
    NIS for measurement ``z``, with (z_pred, H, nis), or (−1, None, None, inf) if none."""
    best = (-1, None, None, math.inf)
    for j, m in enumerate(landmarks):
        z_pred, H = model(x, m)
        nu = innovation(z, z_pred, angular)
        value = nis(nu, H @ P @ H.T + Rm)
        if value <= gate and value < best[3]:
            best = (j, z_pred, H, value)
    return best
