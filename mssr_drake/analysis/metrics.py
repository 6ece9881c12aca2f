"""Metrics of a run: pure numpy functions over logged signals."""

import numpy as np

from mssr_drake.numeric import wrap_angle
from mssr_drake.systems.navigation.lyapunov_math import lyapunov_function, navigation_variables

#: A pose-control run has reached its goal when it ends this close to it
#: (the fig. 12 acceptance: 1 cm and 1°).
REACHED_POSITION_M = 0.01
REACHED_HEADING_DEG = 1.0


def lyapunov_tolerance(V0: float) -> float:
    """How much V may rise between samples and still count as nonincreasing.

    V is evaluated on the integrated pose, so a rise this small is rounding
    and integration error, not the law: 1e-9·max(V(0), 1). (Away from the
    goal V falls by about h·(k_v ρ² cos²α + k_α α²) per step of h, far more;
    at the goal the controller stops and V stays put.)
    """
    return 1e-9 * max(V0, 1.0)


def final_pose_error(pose, goal):
    """(position error [m], heading error [deg]) of the last pose of ``pose`` (N, 3)."""
    pose = np.asarray(pose)
    goal = np.asarray(goal)
    position = float(np.hypot(*(pose[-1, :2] - goal[:2])))
    heading = float(np.degrees(abs(wrap_angle(pose[-1, 2] - goal[2]))))
    return position, heading


def lyapunov_along(pose, goal, *, h):
    """V (eq. 20) at every pose of ``pose`` (N, 3)."""
    rho, alpha, phi = navigation_variables(pose, np.broadcast_to(goal, np.shape(pose)))
    return lyapunov_function(rho, alpha, phi, h=h)


def largest_increase(values) -> float:
    """The largest step-to-step increase of a sequence (0 if it never increases)."""
    values = np.asarray(values)
    if values.shape[-1] < 2:
        return 0.0
    return float(max(0.0, np.max(np.diff(values, axis=-1))))
