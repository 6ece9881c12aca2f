"""Benchmark: our EKF's predict + update against filterpy's ExtendedKalmanFilter.

The same model (eq. 2, 5–7 predict; compass and range-bearing landmark
updates, Joseph form), the same inputs and measurements, side by side in one
run. The two estimates must agree to 1e-9; the ratio of their times is
printed (goal, issue 26: at most 0.4 of filterpy's time).

    pip install -r benchmarks/requirements.txt     # filterpy, for this script only
    python benchmarks/bench_ekf.py [--steps 20000] [--repeats 5]
"""

import argparse
import math
import time

import numpy as np

from mssr_drake.systems.navigation import ekf_math

R_WHEEL, L_BASE, DT, DELTA = 0.08, 0.40, 0.02, 0.01
R_COMPASS = np.array([[math.radians(0.6) ** 2]])
R_LANDMARK = np.diag([0.05**2, math.radians(1.0) ** 2])
LASER = (0.23, 0.0)


def sequence(steps, seed=0):
    """One shared sequence: a true trajectory, its noisy wheel speeds, and the compass and
    landmark measurements taken from the truth (so the innovations are real ones, angle
    wrapping included: the heading runs through ±π many times)."""
    rng = np.random.default_rng(seed)
    true_wheels = rng.uniform(2, 10, (steps, 2))
    wheels = true_wheels * (1 + rng.normal(0, math.sqrt(DELTA), (steps, 2)))
    landmarks = rng.uniform(-8, 8, (16, 2))
    x = np.zeros(3)
    compass = np.empty(steps)
    measured = np.empty((steps, 2))
    for k in range(steps):
        x, _, _ = ekf_math.odometry_predict(x, true_wheels[k, 0], true_wheels[k, 1], DT,
                                            R_WHEEL, L_BASE)
        x[2] = ekf_math.wrap(x[2])
        compass[k] = ekf_math.wrap(x[2] + rng.normal(0, math.radians(0.6)))
        z, _ = ekf_math.range_bearing(x, landmarks[k % 16], LASER)
        measured[k] = z + rng.normal(0, [0.05, math.radians(1.0)])
    return wheels, landmarks, compass, measured


def run_ours(steps, data):
    wheels, landmarks, compass, measured = data
    x, P = np.zeros(3), np.diag([1e-3, 1e-3, 1e-4])
    out = np.empty((steps, 3))
    for k in range(steps):
        x, P = ekf_math.predict(x, P, wheels[k, 0], wheels[k, 1], DT, R=R_WHEEL, L=L_BASE,
                                delta=DELTA)
        if k % 5 == 0:
            z_pred, H = ekf_math.heading(x)
            x, P, _, _ = ekf_math.gated_update(x, P, [compass[k]], z_pred, H, R_COMPASS,
                                               [0], 1e12)
        if k % 3 == 0:
            m = landmarks[k % 16]
            z_pred, H = ekf_math.range_bearing(x, m, LASER)
            x, P, _, _ = ekf_math.gated_update(x, P, measured[k], z_pred, H, R_LANDMARK,
                                               [1], 1e12)
        out[k] = x
    return out


def run_filterpy(steps, data):
    from filterpy.kalman import ExtendedKalmanFilter

    wheels, landmarks, compass, measured = data
    f3 = ExtendedKalmanFilter(dim_x=3, dim_z=1)
    f3.x = np.zeros((3, 1))
    f3.P = np.diag([1e-3, 1e-3, 1e-4])
    out = np.empty((steps, 3))

    def residual(a, b, angular):
        y = a - b
        y[angular] = ekf_math.wrap(y[angular])
        return y

    for k in range(steps):
        x = f3.x.ravel()
        x_next, A, W = ekf_math.odometry_predict(x, wheels[k, 0], wheels[k, 1], DT, R_WHEEL, L_BASE)
        Q = np.diag([DELTA * wheels[k, 0] ** 2, DELTA * wheels[k, 1] ** 2])
        f3.F, f3.Q = A, W @ Q @ W.T
        f3.predict()                     # P = F P Fᵀ + Q (filterpy's x = F x is replaced below)
        x_next[2] = ekf_math.wrap(x_next[2])
        f3.x = x_next.reshape(3, 1)
        if k % 5 == 0:
            z = np.array([[compass[k]]])
            f3.update(z, lambda s: np.array([[0.0, 0.0, 1.0]]), lambda s: s[2:3], R=R_COMPASS,
                      residual=lambda a, b: residual(a, b, [0]))
            f3.x[2, 0] = ekf_math.wrap(f3.x[2, 0])
        if k % 3 == 0:
            m = landmarks[k % 16]
            z = measured[k].reshape(2, 1)
            f3.update(z, lambda s: ekf_math.range_bearing(s.ravel(), m, LASER)[1],
                      lambda s: ekf_math.range_bearing(s.ravel(), m, LASER)[0].reshape(2, 1),
                      R=R_LANDMARK, residual=lambda a, b: residual(a, b, [1]))
            f3.x[2, 0] = ekf_math.wrap(f3.x[2, 0])
        out[k] = f3.x.ravel()
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    data = sequence(args.steps)
    ours, theirs = run_ours(args.steps, data), run_filterpy(args.steps, data)
    difference = float(np.max(np.abs(ours - theirs)))
    t_ours, t_theirs = [], []
    for _ in range(args.repeats):  # interleaved
        start = time.perf_counter()
        run_ours(args.steps, data)
        t_ours.append(time.perf_counter() - start)
        start = time.perf_counter()
        run_filterpy(args.steps, data)
        t_theirs.append(time.perf_counter() - start)
    a, b = np.median(t_ours), np.median(t_theirs)
    steps_with_updates = args.steps
    print(f"{args.steps} predict steps, a compass update every 5th, a landmark update every 3rd")
    print(f"largest difference between the two estimates: {difference:.3g} "
          f"({'agree to 1e-9' if difference < 1e-9 else 'DO NOT agree to 1e-9'})")
    print(f"ours     {a * 1e6 / steps_with_updates:7.1f} µs per step  (median of {args.repeats})")
    print(f"filterpy {b * 1e6 / steps_with_updates:7.1f} µs per step")
    print(f"ratio (ours / filterpy): {a / b:.2f}  (goal <= 0.4, issue 26: "
          f"{'met' if a <= 0.4 * b else 'NOT met'})")


if __name__ == "__main__":
    main()
