"""The pose-control closed loop as one vectorised numpy loop over many runs.

It is the same math as the Drake diagram (:func:`pose_control_step` of the
controller, :func:`differential_drive_derivatives` of the plant), the same
zero-order hold at the controller's period and the same fixed-step RK3 as the
default ``SimulatorConfig``, applied to N initial conditions at once. The
stability studies use it to cover thousands of initial conditions in seconds;
a test checks that it reproduces the Drake diagram's trajectories.
"""

import dataclasses as dc

import numpy as np

from mssr_drake.analysis.metrics import lyapunov_along
from mssr_drake.kinematics import differential_drive_derivatives
from mssr_drake.numeric import wrap_angle
from mssr_drake.scenario import Scenario
from mssr_drake.systems.navigation.lyapunov_math import pose_control_step
from mssr_drake.systems.station.sensors_math import bounded_pose_error


def rk3_step(f, x, h):
    """One step of Kutta's third-order method (the Drake RungeKutta3Integrator's)."""
    k1 = f(x)
    k2 = f(x + (h / 2) * k1)
    k3 = f(x + h * (2 * k2 - k1))
    return x + (h / 6) * (k1 + 4 * k2 + k3)


@dc.dataclass
class BatchResult:
    """What :func:`simulate_batch` recorded, at every controller update time."""

    t: np.ndarray              # (K,)
    final_pose: np.ndarray     # (N, 3)
    V: np.ndarray              # (N, K) Lyapunov function along the true pose
    at_goal: np.ndarray        # (N, K) the controller's at_goal flag
    position_error: np.ndarray  # (N, K) true distance to the goal [m]
    heading_error: np.ndarray   # (N, K) true |θ − θ₂| wrapped [rad]
    pose: np.ndarray | None    # (len(record), K, 3) the recorded trajectories
    v: np.ndarray | None       # (len(record), K)
    omega: np.ndarray | None   # (len(record), K)

    def time_to_goal(self) -> np.ndarray:
        """The first time at_goal is set, per run (NaN where it never is)."""
        hit = self.at_goal > 0.5
        first = np.argmax(hit, axis=1)
        return np.where(hit.any(axis=1), self.t[first], np.nan)


def simulate_batch(scenario: Scenario, poses0, goals, *, duration: float,
                   noise_rng: np.random.Generator | None = None,
                   record: slice | np.ndarray | None = None) -> BatchResult:
    """Simulates N closed loops of ``scenario``'s controller and robot at once.

    ``poses0`` and ``goals`` are (N, 3). With ``noise_rng``, the controller
    is fed the pose with the bounded noise of ``scenario.pose_sensor``
    (eq. 21–22), drawn once per controller period. ``record`` selects the
    runs whose full trajectories are kept.
    """
    controller, robot = scenario.controller, scenario.robot
    poses = np.array(poses0, dtype=float)
    goals = np.broadcast_to(np.asarray(goals, dtype=float), poses.shape)
    n = poses.shape[0]
    period = controller.update_period
    substeps = max(1, int(np.ceil(period / scenario.simulator_config.max_step_size - 1e-9)))
    h = period / substeps
    steps = int(round(duration / period))
    t = np.arange(steps + 1) * period
    V = np.empty((n, steps + 1))
    at_goal = np.zeros((n, steps + 1))
    position_error = np.empty((n, steps + 1))
    heading_error = np.empty((n, steps + 1))
    rec = np.arange(n)[record] if record is not None else None
    rec_pose = np.empty((len(rec), steps + 1, 3)) if rec is not None else None
    rec_v = np.empty((len(rec), steps + 1)) if rec is not None else None
    rec_omega = np.empty((len(rec), steps + 1)) if rec is not None else None
    at_goal_now = np.zeros(n)
    aligning_now = np.zeros(n)

    for k in range(steps + 1):
        measured = poses
        if noise_rng is not None:
            measured = poses + bounded_pose_error(noise_rng.random((n, 3)), scenario.pose_sensor)
        step = pose_control_step(measured, goals, at_goal_now, controller, robot, aligning_now)
        at_goal_now, aligning_now = step["at_goal"], step["aligning"]
        V[:, k] = lyapunov_along(poses, goals, h=controller.h)
        at_goal[:, k] = at_goal_now
        offset = goals[:, :2] - poses[:, :2]
        position_error[:, k] = np.hypot(offset[:, 0], offset[:, 1])
        heading_error[:, k] = np.abs(wrap_angle(poses[:, 2] - goals[:, 2]))
        if rec is not None:
            rec_pose[:, k] = poses[rec]
            rec_v[:, k] = step["v"][rec]
            rec_omega[:, k] = step["omega"][rec]
        if k == steps:
            break
        omega_R, omega_L = step["omega_R"], step["omega_L"]

        def f(x):
            return differential_drive_derivatives(x, omega_R, omega_L, robot)[0]

        for _ in range(substeps):
            poses = rk3_step(f, poses, h)

    return BatchResult(t=t, final_pose=poses, V=V, at_goal=at_goal,
                       position_error=position_error, heading_error=heading_error,
                       pose=rec_pose, v=rec_v, omega=rec_omega)


def poses_from_navigation_variables(rho, alpha, phi, goal):
    """Robot poses whose (ρ, α, φ) relative to ``goal`` (3,) are the given ones (eq. 17)."""
    rho, alpha, phi = np.broadcast_arrays(np.asarray(rho, float), np.asarray(alpha, float),
                                          np.asarray(phi, float))
    bearing = phi + goal[2]            # φ = bearing − θ₂
    x = goal[0] - rho * np.cos(bearing)
    y = goal[1] - rho * np.sin(bearing)
    theta = bearing - alpha            # α = bearing − θ
    return np.stack([x, y, theta], axis=-1)
