import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mssr_drake.systems.navigation.ekf_math import (
    RANGE_BIAS,
    STATE_SIZE,
    associate,
    bearing,
    chi2_gate,
    gated_update,
    heading,
    odometry_predict,
    pose_back,
    predict,
    range_bearing,
    wrap,
)

finite = st.floats(-5, 5, allow_nan=False)


def _numeric_jacobian(f, x, eps=1e-6):
    return np.column_stack([(f(x + eps * e) - f(x - eps * e)) / (2 * eps) for e in np.eye(x.size)])


@given(finite, finite, st.floats(-3, 3), st.floats(-20, 20), st.floats(-20, 20))
def test_odometry_jacobians(x, y, th, wR, wL):
    state = np.array([x, y, th])
    _, A, W = odometry_predict(state, wR, wL, 0.02, 0.08, 0.4)
    np.testing.assert_allclose(A, _numeric_jacobian(
        lambda s: odometry_predict(s, wR, wL, 0.02, 0.08, 0.4)[0], state), atol=1e-7)
    np.testing.assert_allclose(W, _numeric_jacobian(
        lambda u: odometry_predict(state, u[0], u[1], 0.02, 0.08, 0.4)[0], np.array([wR, wL])),
        atol=1e-7)


small = st.floats(-0.05, 0.05)


@given(finite, finite, st.floats(-3, 3), small, small, small, small, st.floats(-20, 20),
       st.floats(-20, 20))
def test_augmented_odometry_jacobians(x, y, th, e_R, e_L, e_b, b, wR, wL):
    """With the wheel errors in the state, A has their columns (and b's, which odometry
    leaves alone)."""
    state = np.array([x, y, th, e_R, e_L, e_b, b])
    x_next, A, W = odometry_predict(state, wR, wL, 0.02, 0.08, 0.4)
    np.testing.assert_array_equal(x_next[3:], state[3:])
    np.testing.assert_allclose(A, _numeric_jacobian(
        lambda s: odometry_predict(s, wR, wL, 0.02, 0.08, 0.4)[0], state), atol=1e-7)
    np.testing.assert_allclose(W, _numeric_jacobian(
        lambda u: odometry_predict(state, u[0], u[1], 0.02, 0.08, 0.4)[0], np.array([wR, wL])),
        atol=1e-7)


def test_augmented_odometry_drives_the_erroneous_wheels():
    """e_R, e_L, e_b scale the radii and the wheel base as the plant's actual wheels do."""
    state = np.array([0, 0, 0, 0.01, -0.01, 0.02, 0.0])
    x, _, _ = odometry_predict(state, 10.0, 10.0, 0.1, 0.08, 0.4)
    ds_R, ds_L = 0.08 * 1.01, 0.08 * 0.99
    dth = (ds_R - ds_L) / (0.4 * 1.02)
    np.testing.assert_allclose(x[:3], [(ds_R + ds_L) / 2 * math.cos(dth / 2),
                                       (ds_R + ds_L) / 2 * math.sin(dth / 2), dth])


@given(finite, finite, st.floats(-3.1, 3.1), small, finite, finite)
def test_augmented_measurement_jacobians(x, y, th, b, mx, my):
    state = np.array([x, y, th, 0.01, -0.01, 0.02, b])
    m = np.array([mx, my])
    if np.hypot(*(m - state[:2])) < 0.5:
        return
    z, H = range_bearing(state, m, (0.23, 0.04))
    assert z[0] == pytest.approx(range_bearing(state[:3], m, (0.23, 0.04))[0][0] + b)
    np.testing.assert_allclose(H, _numeric_jacobian(
        lambda s: range_bearing(s, m, (0.23, 0.04))[0], state), atol=1e-6)
    assert H[1, RANGE_BIAS] == 0 and heading(state)[1].shape == (1, STATE_SIZE)


def test_eq2_straight_and_turning():
    x, _, _ = odometry_predict(np.zeros(3), 10.0, 10.0, 0.1, 0.08, 0.4)
    np.testing.assert_allclose(x, [0.08, 0, 0])
    x, _, _ = odometry_predict(np.zeros(3), 10.0, 0.0, 0.1, 0.08, 0.4)
    np.testing.assert_allclose(x, [0.04 * math.cos(0.1), 0.04 * math.sin(0.1), 0.2])


@given(finite, finite, st.floats(-3.1, 3.1), finite, finite)
def test_measurement_jacobians(x, y, th, mx, my):
    state = np.array([x, y, th])
    m = np.array([mx, my])
    offset = (0.23, 0.04)
    if np.hypot(*(m - state[:2])) < 0.5:
        return  # the bearing is singular at the landmark
    z, H = range_bearing(state, m, offset)
    Hn = _numeric_jacobian(lambda s: range_bearing(s, m, offset)[0], state)
    np.testing.assert_allclose(H, Hn, atol=1e-6)
    zb, Hb = bearing(state, m, offset)
    np.testing.assert_allclose(Hb, Hn[1:], atol=1e-6)
    zh, Hh = heading(state)
    assert zh[0] == th and Hh.tolist() == [[0, 0, 1]]


def test_chi2_gates():
    assert chi2_gate(0.997, 1) == pytest.approx(8.8075, abs=1e-3)
    assert chi2_gate(0.997, 2) == pytest.approx(11.6183, abs=1e-3)
    with pytest.raises(ValueError):
        chi2_gate(1.0, 1)


def test_gate_rejects_outliers_and_nan():
    x, P = np.zeros(3), np.diag([0.01, 0.01, 0.01])
    z_pred, H = heading(x)
    Rm = np.array([[1e-4]])
    _, _, value, ok = gated_update(x, P, [0.05], z_pred, H, Rm, [0], chi2_gate(0.997, 1))
    assert ok and value == pytest.approx(0.05**2 / 0.0101)
    _, _, _, ok = gated_update(x, P, [1.0], z_pred, H, Rm, [0], chi2_gate(0.997, 1))
    assert not ok
    x2, P2, value, ok = gated_update(x, P, [np.nan], z_pred, H, Rm, [0], 9.0)
    assert not ok and np.array_equal(x2, x) and np.array_equal(P2, P)


def test_angle_innovation_is_wrapped():
    x, P = np.array([0.0, 0.0, math.pi - 0.01]), np.diag([0.01, 0.01, 0.01])
    z_pred, H = heading(x)
    x2, _, value, ok = gated_update(x, P, [-math.pi + 0.01], z_pred, H, np.array([[1e-4]]),
                                    [0], 9.0)
    assert ok and value < 0.1
    assert abs(wrap(x2[2] - math.pi)) < 0.02


def test_nearest_neighbour_association():
    x, P = np.zeros(3), np.diag([0.01, 0.01, 0.001])
    landmarks = [np.array([3.0, 0.0]), np.array([3.0, 1.0]), np.array([-3.0, 0.0])]
    Rm = np.diag([0.02**2, math.radians(1) ** 2])
    z, _ = range_bearing(x, landmarks[1])
    j, _, _, value = associate(x, P, z + [0.01, 0.005], landmarks, range_bearing, Rm, [1],
                               chi2_gate(0.997, 2))
    assert j == 1 and value < 11.6
    j, *_ = associate(x, P, np.array([10.0, 2.0]), landmarks, range_bearing, Rm, [1], 11.6)
    assert j == -1


def test_covariance_stays_symmetric_positive_definite_over_1e5_steps():
    """The augmented filter (pose and the run's systematic errors), as the Ekf runs it."""
    rng = np.random.default_rng(42)
    x, P = np.zeros(STATE_SIZE), np.diag([0.01, 0.01, 0.01, 1e-5, 1e-5, 1e-4, 1e-4])
    landmarks = rng.uniform(-10, 10, (8, 2))
    Rm2 = np.diag([0.02**2, math.radians(0.5) ** 2])
    worst = math.inf
    for k in range(100_000):
        wR, wL = rng.uniform(-12, 12, 2)
        x, P = predict(x, P, wR, wL, 0.02, R=0.08, L=0.4, delta=0.01, q_floor=1e-6,
                       error_walk=1e-4)
        if k % 3 == 0:
            z_pred, H = heading(x)
            x, P, _, _ = gated_update(x, P, [x[2] + rng.normal(0, 0.01)], z_pred, H,
                                      np.array([[1e-4]]), [0], 1e9)
        if k % 5 == 0:
            m = landmarks[k % 8]
            z_pred, H = range_bearing(x, m, (0.23, 0.0))
            x, P, _, _ = gated_update(x, P, z_pred + rng.normal(0, [0.02, 0.01]), z_pred, H,
                                      Rm2, [1], 1e9)
        if k % 997 == 0:
            assert np.array_equal(P, P.T)
            worst = min(worst, np.linalg.eigvalsh(P).min())
    assert np.array_equal(P, P.T)
    assert np.linalg.eigvalsh(P).min() > 0 and worst > 0


@given(finite, finite, st.floats(-3, 3), st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1),
       st.floats(-3, 3))
def test_pose_back_undoes_the_odometry_motion(x, y, th, bx, by, dth, th_odo):
    """Taken back by the motion odometry made (in its own frame), the estimate is where the
    same motion, made from there, ends at the estimate; J is its Jacobian."""
    def moved(p, b, d):
        c, s = math.cos(p[2]), math.sin(p[2])
        return np.array([p[0] + c * b[0] - s * b[1], p[1] + s * b[0] + c * b[1], wrap(p[2] + d)])

    then_odo = np.array([0.3, -0.2, th_odo])
    now_odo = moved(then_odo, (bx, by), dth)
    state = np.array([x, y, th, 0.01, 0.0, 0.0, 0.005])
    back, J = pose_back(state, now_odo, then_odo)
    np.testing.assert_allclose(moved(back, (bx, by), dth)[:2], state[:2], atol=1e-9)
    assert abs(wrap(moved(back, (bx, by), dth)[2] - th)) < 1e-9
    np.testing.assert_array_equal(back[3:], state[3:])
    np.testing.assert_allclose(J, _numeric_jacobian(
        lambda s: pose_back(s, now_odo, then_odo)[0], state), atol=1e-6)



def _kalman(x, P, z, H, Rm):
    K = P @ H.T @ np.linalg.inv(H @ P @ H.T + Rm)
    return x + K @ (z - H @ x), P - K @ H @ P


def _linear_case(seed, n=4):
    rng = np.random.default_rng(seed)

    def spd(scale, m=n):
        M = rng.normal(size=(m, m))
        return scale * (M @ M.T + m * np.eye(m))

    return dict(x=rng.normal(size=n) * 0.1, P=spd(0.01),
                A=[np.eye(n) + 0.1 * rng.normal(size=(n, n)) for _ in range(2)],
                Q=[spd(0.003), spd(0.002)], H=[rng.normal(size=(2, n)) for _ in range(2)],
                R=[spd(0.001, 2), spd(0.002, 2)])


def _delayed_filter(c, x, z_now, z_then, *, now_too):
    """Two predict steps from t₀; after the first a measurement of the present (if
    ``now_too``), after the second one of x(t₀) — fused with the lag terms."""
    from mssr_drake.systems.navigation.ekf_math import (
        delayed_gated_update,
        lag_correct,
        lag_predict,
    )

    n = len(x)
    (A1, A2), (Q1, Q2), (H1, H0), (R1, R0) = c["A"], c["Q"], c["H"], c["R"]
    lag, P, none = np.zeros((1, 2, n, n)), c["P"], np.zeros((2, n, n))
    x, P, lag = A1 @ x, A1 @ P @ A1.T + Q1, lag_predict(lag, A1, Q1)
    if now_too:
        x, P, _, ok, gain = delayed_gated_update(x, P, z_now, H1 @ x, H1, np.eye(n), none, R1,
                                                 [], np.inf)
        lag = lag_correct(lag, [0.0], 1.0, none, gain)
    lag = np.concatenate([lag, np.zeros((1, 2, n, n))])
    x, P, lag = A2 @ x, A2 @ P @ A2.T + Q2, lag_predict(lag, A2, Q2)
    J = np.linalg.inv(A2 @ A1)                   # x(t₀) from x now, the noise aside
    x, P, _, ok, _ = delayed_gated_update(x, P, z_then, H0 @ (J @ x), H0, J, lag[0], R0, [],
                                          np.inf)
    assert ok
    return x, P


def test_a_delayed_measurement_is_fused_as_the_clone_of_its_time_would_be():
    """A linear system: the state at t₀ carried as a clone through two predict steps, then a
    measurement of x(t₀): the lag terms give the augmented filter's estimate and
    covariance of the present."""
    c = _linear_case(5)
    n = len(c["x"])
    (A1, A2), (Q1, Q2), H0, R0 = c["A"], c["Q"], c["H"][1], c["R"][1]
    z0 = np.array([0.07, -0.03])
    F = lambda A: np.block([[A, np.zeros((n, n))], [np.zeros((n, n)), np.eye(n)]])  # noqa: E731
    G = lambda Q: np.block([[Q, np.zeros((n, n))], [np.zeros((n, 2 * n))]])        # noqa: E731
    xa, Pa = np.concatenate([c["x"], c["x"]]), np.block([[c["P"], c["P"]], [c["P"], c["P"]]])
    for A, Q in ((A1, Q1), (A2, Q2)):
        xa, Pa = F(A) @ xa, F(A) @ Pa @ F(A).T + G(Q)
    xa, Pa = _kalman(xa, Pa, z0, np.hstack([np.zeros((2, n)), H0]), R0)
    x, P = _delayed_filter(c, c["x"], None, z0, now_too=False)
    np.testing.assert_allclose(x, xa[:n], atol=1e-12)
    np.testing.assert_allclose(P, Pa[:n, :n], atol=1e-12)


def test_the_delayed_measurements_covariance_is_the_estimates_error_covariance():
    """With a measurement of the present in between, the lag terms still give the true
    covariance of the estimate's error (sampled), where fusing the delayed measurement as
    one of the present moved back (the old way) claims less than the error has."""
    c = _linear_case(7)
    n = len(c["x"])
    rng = np.random.default_rng(8)
    (A1, A2), (Q1, Q2), (H1, H0), (R1, R0) = c["A"], c["Q"], c["H"], c["R"]
    N = 2000
    draw = lambda cov: rng.multivariate_normal(np.zeros(len(cov)), cov, size=N)  # noqa: E731
    x0 = c["x"] + draw(c["P"])
    x1 = x0 @ A1.T + draw(Q1)
    x2 = x1 @ A2.T + draw(Q2)
    z1, z0 = x1 @ H1.T + draw(R1), x0 @ H0.T + draw(R0)
    errors, P = [], None
    for k in range(N):
        x, P = _delayed_filter(c, c["x"], z1[k], z0[k], now_too=True)
        errors.append(x - x2[k])
    sampled = np.cov(np.array(errors).T)
    ratio = np.linalg.eigvals(np.linalg.solve(P, sampled)).real
    assert ratio.min() > 0.9 and ratio.max() < 1.1                 # (2000 samples: ±3 %)
    # the old way: the noise since t₀ taken as known
    P_old = A1 @ c["P"] @ A1.T + Q1
    P_old = _kalman(np.zeros(n), P_old, np.zeros(2), H1, R1)[1]
    P_old = A2 @ P_old @ A2.T + Q2
    P_old = _kalman(np.zeros(n), P_old, np.zeros(2), H0 @ np.linalg.inv(A2 @ A1), R0)[1]
    assert np.linalg.eigvals(np.linalg.solve(P_old, sampled)).real.max() > 2


@given(st.sampled_from([3, 6, STATE_SIZE]), st.integers(1, 3), st.integers(0, 2 ** 32 - 1))
def test_the_compiled_steps_are_the_plain_formulas(n, m, seed):
    """predict and gated_update are compiled (numba): they are eq. 6 (A P Aᵀ + W Q Wᵀ, from
    odometry_predict's A and W) and eq. 8–10 in Joseph form (joseph_update, numpy's own
    products and solve) to a few ulps, and the NIS gate refuses as those would."""
    from mssr_drake.systems.navigation.ekf_math import innovation, joseph_update, nis

    rng = np.random.default_rng(seed)
    x = np.concatenate([rng.normal(0, 3, 3), rng.normal(0, 0.01, n - 3)])
    G = rng.normal(size=(n, n))
    P = G @ G.T * 0.01 + 1e-4 * np.eye(n)
    wR, wL = rng.uniform(-10, 10, 2)
    x_next, P_next = predict(x, P, wR, wL, 0.02, R=0.08, L=0.4, delta=0.01, q_floor=1e-6)
    moved, A, W = odometry_predict(x, wR, wL, 0.02, 0.08, 0.4)
    Q = W @ np.diag([0.01 * wR ** 2 + 1e-6, 0.01 * wL ** 2 + 1e-6]) @ W.T
    np.testing.assert_allclose(x_next[:2], moved[:2], rtol=1e-15, atol=1e-15)
    assert x_next[2] == pytest.approx(wrap(moved[2]), abs=1e-15)
    np.testing.assert_allclose(P_next, A @ P @ A.T + Q, rtol=1e-12, atol=1e-15)
    H = rng.normal(size=(m, n))
    Rm = np.diag(rng.uniform(0.01, 0.1, m))
    z, z_pred = rng.normal(0, 3, m), rng.normal(0, 3, m)
    nu = innovation(z, z_pred, [0])
    S = H @ P @ H.T + Rm
    expected = nis(nu, S)
    x_new, P_new, value, ok = gated_update(x, P, z, z_pred, H, Rm, [0], 1e12)
    x_ref, P_ref = joseph_update(x, P, nu, H, Rm, S)
    assert ok and value == pytest.approx(expected, rel=1e-12)
    np.testing.assert_allclose(x_new, x_ref, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(P_new, P_ref, rtol=1e-10, atol=1e-15)
    _, P_kept, _, refused = gated_update(x, P, z, z_pred, H, Rm, [0], 0.5 * expected)
    assert not refused and P_kept is P


@settings(max_examples=100, deadline=None)
@given(st.integers(0, 30), st.sampled_from([3, 6, 7]), st.integers(0, 2 ** 32 - 1))
def test_the_compiled_lag_predict_is_the_matrix_products(k, n, seed):
    """The lag terms' predict by A's nonzero terms is A (·) Aᵀ + Q for each of the 2k
    matrices, for a step's own sparse A and a dense one alike."""
    from mssr_drake.systems.navigation.ekf_math import lag_predict, process_model

    rng = np.random.default_rng(seed)
    lag = rng.normal(size=(k, 2, n, n))
    x = np.concatenate([rng.normal(size=3), rng.normal(0, 0.02, n - 3)])
    _, A, Q = process_model(x, rng.normal(0, 5), rng.normal(0, 5), 0.02, R=0.1, L=0.4,
                            delta=0.01, error_walk=0.01)
    for A_k in (A, rng.normal(size=(n, n))):
        np.testing.assert_allclose(lag_predict(lag, A_k, Q), A_k @ lag @ A_k.T + Q,
                                   rtol=1e-12, atol=1e-12)
