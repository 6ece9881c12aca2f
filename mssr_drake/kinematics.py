"""The differential-drive base's kinematics: eq. 2 (odometry) and eq. 18 (the unicycle).

Both halves of the diagram use them — the simulated plant integrates eq. 18, the
controller and the safety arbiter turn twists into wheel speeds, the EKF and the
hardware station's odometry integrate eq. 2 — so they live below both. Each law is
written once over a :mod:`mssr_drake.numeric` namespace: floats, arrays, AutoDiffXd
and symbolic expressions alike.
"""

import dataclasses as dc
import math

from mssr_drake.numeric import Ops, namespace
from mssr_drake.scenario import RobotParams


def wheel_speeds_to_twist(omega_R, omega_L, *, wheel_radius, wheel_base):
    """(ω_R, ω_L) [rad/s] -> (v [m/s], ω [rad/s]).

    Eq. 2 per unit time: v = R (ω_R + ω_L)/2, ω = R (ω_R − ω_L)/L.
    """
    v = wheel_radius * (omega_R + omega_L) / 2
    omega = wheel_radius * (omega_R - omega_L) / wheel_base
    return v, omega


def twist_to_wheel_speeds(v, omega, *, wheel_radius, wheel_base):
    """(v, ω) -> (ω_R, ω_L), the inverse of :func:`wheel_speeds_to_twist`."""
    omega_R = (v + omega * wheel_base / 2) / wheel_radius
    omega_L = (v - omega * wheel_base / 2) / wheel_radius
    return omega_R, omega_L


def clip_wheel_speeds(omega_R, omega_L, *, max_wheel_speed, xp: Ops | None = None):
    """Each motor saturates on its own at ±max_wheel_speed (what a motor does)."""
    xp = xp or namespace(omega_R, omega_L)
    return (xp.clip(omega_R, -max_wheel_speed, max_wheel_speed),
            xp.clip(omega_L, -max_wheel_speed, max_wheel_speed))


def unicycle_derivatives(theta, v, omega, xp: Ops | None = None):
    """Eq. 18: Ẋ = v cos θ, Ẏ = v sin θ, θ̇ = ω."""
    xp = xp or namespace(theta)
    return v * xp.cos(theta), v * xp.sin(theta), omega


@dc.dataclass(frozen=True)
class WheelGeometry:
    """The wheels the robot really has: right and left radii and the wheel base [m].

    They differ from the nominal RobotParams by the systematic odometry errors
    (UMBmark); the plant drives with these, the odometry assumes the nominal.
    """

    right_radius: float
    left_radius: float
    wheel_base: float

    @staticmethod
    def nominal(robot: RobotParams) -> "WheelGeometry":
        return WheelGeometry(robot.wheel_radius, robot.wheel_radius, robot.wheel_base)


def differential_drive_derivatives(pose, omega_R, omega_L, robot: RobotParams,
                                   wheels: WheelGeometry | None = None, xp: Ops | None = None):
    """d/dt (x, y, θ) for wheel speed commands, after the motors' limits (eq. 18 with eq. 2's
    wheel model).

    ``pose`` is (..., 3) (or three scalars); the wheel speeds broadcast against its
    components. ``wheels`` are the actual wheels (default: the nominal ones).
    Returns (pose_dot (..., 3), (ω_R, ω_L) actually turned at).
    """
    xp = xp or namespace(pose, omega_R, omega_L)
    _, _, theta = xp.unstack(pose)
    omega_R, omega_L = clip_wheel_speeds(omega_R, omega_L, max_wheel_speed=robot.max_wheel_speed,
                                         xp=xp)
    w = wheels if wheels is not None else WheelGeometry.nominal(robot)
    # v = (R_R ω_R + R_L ω_L)/2, ω = (R_R ω_R − R_L ω_L)/L
    v = (w.right_radius * omega_R + w.left_radius * omega_L) / 2
    omega = (w.right_radius * omega_R - w.left_radius * omega_L) / w.wheel_base
    xdot, ydot, thetadot = unicycle_derivatives(theta, v, omega, xp)
    return xp.stack([xdot, ydot, thetadot]), (omega_R, omega_L)


def odometry_arc(pose, omega_R, omega_L, dt, right_radius, left_radius, wheel_base):
    """Eq. 2 in Python floats: the pose (x, y, θ) after Δt at wheel speeds (ω_R, ω_L) on
    wheels of those radii and base:

        Δs = (R_R ω_R + R_L ω_L) Δt / 2,  Δθ = (R_R ω_R − R_L ω_L) Δt / L
        x⁺ = x + Δs cos(θ + Δθ/2),  y⁺ = y + Δs sin(θ + Δθ/2),  θ⁺ = θ + Δθ

    Returns (pose⁺ as a tuple, (Δs, Δθ, cos and sin of the mid heading)), the latter for
    the EKF's Jacobians. θ⁺ is not wrapped.
    """
    x, y, theta = pose
    ds_R, ds_L = dt * right_radius * omega_R, dt * left_radius * omega_L
    ds = (ds_R + ds_L) / 2
    dth = (ds_R - ds_L) / wheel_base
    mid = theta + dth / 2
    c, s = math.cos(mid), math.sin(mid)
    return (x + ds * c, y + ds * s, theta + dth), (ds, dth, c, s)

