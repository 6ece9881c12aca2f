"""The Lyapunov-function pose controller's law (§5, eq. 17–20, after Aicardi et al. 1995).

The law, as the project uses it (docs/paper.md, errata: the printed ``/ρ`` is dropped)::

    V = ρ²/2 + (α² + h φ²)/2
    v = k_v ρ cos α
    ω = k_α α + k_v (cos α sin α / α)(α + h φ)

so that along eq. 19, V̇ = −k_v ρ² cos²α − k_α α² ≤ 0.

Limits are applied by scaling v and ω by one factor s ∈ (0, 1]. The path's
curvature ω/v is unchanged, and since V̇ is linear in (v, ω) (eq. 19),
V̇(s v, s ω) = s V̇(v, ω) ≤ 0: saturation slows the robot down along the same
Lyapunov-decreasing direction. The stability analysis proves it symbolically.

Every function here is written once over a :mod:`mssr_drake.numeric` namespace
``xp``: the controller's LeafSystem runs :func:`pose_control_step` on Python floats
(``FLOAT``) and, converted, on ``AUTODIFF`` (so ``Linearize`` differentiates the law
that runs); the vectorised analyses run the very same function on arrays (``ARRAY``);
the stability proofs evaluate eq. 19–20 on symbols (``SYMBOLIC``).
"""

import math

import numpy as np

from mssr_drake.kinematics import twist_to_wheel_speeds
from mssr_drake.numeric import (
    ARRAY,
    FLOAT,
    SYMBOLIC,
    Ops,
    namespace,
    sin_over_x,
    uniform_scale,
    wrap_angle,
)
from mssr_drake.scenario import LYAPUNOV_LAWS, LyapunovControllerParams, RobotParams

#: Below this ρ [m] the bearing atan2(Y₂−Y, X₂−X) is undefined (atan2(0, 0));
#: it is taken as θ₂ there, so φ = 0, α = θ₂ − θ, and the law turns the
#: robot in place onto the goal heading (V = α²/2 then decreases).
RHO_UNDEFINED_BEARING = 1e-9


def navigation_variables(pose, goal, xp: Ops | None = None):
    """Eq. 17: (ρ, α, φ) of ``pose`` (..., 3) relative to ``goal`` (..., 3).

    ρ = √((X₂−X)² + (Y₂−Y)²), α = atan2(Y₂−Y, X₂−X) − θ, φ = atan2(Y₂−Y, X₂−X) − θ₂,
    the angles wrapped to (−π, π]. At the goal's position (ρ below
    :data:`RHO_UNDEFINED_BEARING`) the bearing is taken as θ₂.
    """
    xp = xp or namespace(pose, goal)
    return _navigation_variables(*xp.unstack(pose), *xp.unstack(goal), xp)


def _navigation_variables(x, y, theta, gx, gy, gtheta, xp: Ops):
    dx, dy = gx - x, gy - y
    rho = xp.sqrt(dx * dx + dy * dy)
    bearing = xp.atan2(dy, dx)
    if xp is not SYMBOLIC:           # (a symbol's ρ has no value to be below it)
        bearing = xp.where(rho <= RHO_UNDEFINED_BEARING, gtheta, bearing)
    return rho, wrap_angle(bearing - theta, xp), wrap_angle(bearing - gtheta, xp)


def lyapunov_function(rho, alpha, phi, *, h):
    """Eq. 20: V = ρ²/2 + (α² + h φ²)/2."""
    return rho * rho / 2 + (alpha * alpha + h * phi * phi) / 2


def lyapunov_command(rho, alpha, phi, *, k_v, k_alpha, h, law="corrected",
                     xp: Ops | None = None):
    """Eq. 20: the unsaturated (v, ω).

    ``law="as_printed"`` keeps the paper's ``/ρ`` on the cross term (docs/paper.md, errata),
    for which V̇ is not sign-definite; it exists only for the analysis.
    """
    xp = xp or namespace(rho, alpha, phi, k_v)
    cos_alpha = xp.cos(alpha)
    v = k_v * rho * cos_alpha
    cross = k_v * cos_alpha * sin_over_x(alpha, xp) * (alpha + h * phi)
    if law == "as_printed":
        cross = xp.divide(cross, rho)
    elif law != "corrected":
        raise ValueError(f"lyapunov_command: unknown law {law!r} "
                         f"(one of {', '.join(LYAPUNOV_LAWS)})")
    return v, k_alpha * alpha + cross


def navigation_dynamics(rho, alpha, phi, v, omega, xp: Ops | None = None):
    """Eq. 19: (ρ̇, α̇, φ̇) for the unicycle at (ρ, α, φ) driven by (v, ω)."""
    xp = xp or namespace(rho, alpha, phi, v, omega)
    sin_alpha_over_rho = xp.divide(xp.sin(alpha), rho)
    return -v * xp.cos(alpha), -omega + v * sin_alpha_over_rho, v * sin_alpha_over_rho


def lyapunov_derivative(rho, alpha, phi, v, omega, *, h, xp: Ops | None = None):
    """V̇ = ρ ρ̇ + α α̇ + h φ φ̇ along eq. 19 for the command (v, ω)."""
    rho_dot, alpha_dot, phi_dot = navigation_dynamics(rho, alpha, phi, v, omega, xp)
    return rho * rho_dot + alpha * alpha_dot + h * phi * phi_dot


def saturate_uniformly(v, omega, *, max_linear_speed, max_angular_speed, xp: Ops | None = None):
    """Scales (v, ω) by one factor so |v| ≤ v_max and |ω| ≤ ω_max.

    Returns (s v, s ω, s). One factor keeps the curvature ω/v and keeps
    V̇ ≤ 0 (V̇ is linear in (v, ω)).
    """
    xp = xp or namespace(v, omega)
    s = uniform_scale(abs(v) / max_linear_speed, abs(omega) / max_angular_speed, xp=xp)
    return s * v, s * omega, s


def wheel_speed_command(v, omega, robot: RobotParams, xp: Ops | None = None):
    """(v, ω) -> (ω_R, ω_L) with one scale factor for the wheel-speed limit.

    Scaling both wheels by the same factor scales (v, ω) by it too, so this is
    the same Lyapunov-preserving saturation as :func:`saturate_uniformly`.
    Returns (ω_R, ω_L, v, ω) after the scaling.
    """
    xp = xp or namespace(v, omega)
    omega_R, omega_L = twist_to_wheel_speeds(
        v, omega, wheel_radius=robot.wheel_radius, wheel_base=robot.wheel_base)
    s = uniform_scale(abs(omega_R) / robot.max_wheel_speed, abs(omega_L) / robot.max_wheel_speed,
                      xp=xp)
    return s * omega_R, s * omega_L, s * v, s * omega


def limited_command(v, omega, robot: RobotParams, xp: Ops):
    """(v, ω) within the speed limits, then the wheel-speed limit (uniform scaling each);
    returns (ω_R, ω_L, v, ω)."""
    v, omega, _ = saturate_uniformly(v, omega, max_linear_speed=robot.max_linear_speed,
                                     max_angular_speed=robot.max_angular_speed, xp=xp)
    return wheel_speed_command(v, omega, robot, xp)


def pose_control_step(pose, goal, at_goal_before, controller: LyapunovControllerParams,
                      robot: RobotParams, aligning_before=0.0, xp: Ops | None = None) -> dict:
    """One update of the pose controller: eq. 17, eq. 20, the limits and the stop logic.

    ``pose`` and ``goal`` are (x, y, θ) — three floats or AutoDiffXd, or (..., 3)
    arrays for many at once — with the flags ``at_goal_before`` and
    ``aligning_before`` of the previous update. Returns a dict: ``v``, ``omega``
    (after every limit), ``omega_R``, ``omega_L``, ``at_goal`` and ``aligning`` (1.0 or
    0.0) and ``invalid_input`` (1.0 where the pose or the goal was not finite, or the law
    gave no finite command, as the printed law does at ρ = 0: the command is then zero).

    The controller stops (zero command) once both the position and the heading error
    are inside their tolerances, and, having stopped, stays stopped until either
    error exceeds twice its tolerance (hysteresis, so that it does not chatter at the
    boundary). With ``controller.final_alignment``, once inside the position tolerance
    (and until twice it) but not yet the heading's, it turns in place onto the goal
    heading instead of following eq. 20, whose α and φ are ill-defined there: a pose
    estimate that jitters by millimetres would make eq. 20 turn the robot without end
    (see the stability analysis, f).
    """
    xp = xp or namespace(pose, goal)
    if xp is ARRAY:          # (an array's invalid entries are refused below, not warned of)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            return _pose_control_step(pose, goal, at_goal_before, controller, robot,
                                      aligning_before, xp)
    return _pose_control_step(pose, goal, at_goal_before, controller, robot, aligning_before, xp)


def _pose_control_step(pose, goal, at_goal_before, controller, robot, aligning_before, xp):
    c = controller
    x, y, theta = xp.unstack(pose)
    gx, gy, gtheta = xp.unstack(goal)
    # A pose or goal that is not finite makes the law's command NaN (the angles wrap to
    # NaN, never ±inf), which is refused below.
    finite = (xp.isfinite(x) & xp.isfinite(y) & xp.isfinite(theta) & xp.isfinite(gx)
              & xp.isfinite(gy) & xp.isfinite(gtheta))
    rho, alpha, phi = _navigation_variables(x, y, theta, gx, gy, gtheta, xp)
    heading_error = wrap_angle(theta - gtheta, xp)
    v, omega = lyapunov_command(rho, alpha, phi, k_v=c.k_v, k_alpha=c.k_alpha, h=c.h, law=c.law,
                                xp=xp)
    omega_R, omega_L, v, omega = limited_command(v, omega, robot, xp)
    valid = finite & xp.isfinite(omega_R + omega_L)
    # Inside both tolerances; once there, inside twice them (hysteresis). Turning in place
    # onto the heading (final_alignment), begun inside the position tolerance, keeps its
    # twice too: a pose estimate that wanders a few millimetres out while the robot turns
    # would otherwise hold it there, aligned but never at the goal.
    widen = xp.where(at_goal_before > 0.5, 2.0, 1.0)
    near = (at_goal_before > 0.5) | (aligning_before > 0.5)
    widen_position = xp.where(near, 2.0, 1.0) if c.final_alignment else widen
    at_goal = valid & (rho < c.position_tolerance * widen_position) \
        & (abs(heading_error) < math.radians(c.heading_tolerance_deg) * widen)
    aligning = finite & False
    if c.final_alignment:
        aligning = finite & xp.logical_not(at_goal) \
            & (rho < c.position_tolerance * widen_position)
        # Turning in place onto the goal heading: v = 0, ω = −k_α (θ − θ₂), within the limits.
        a_R, a_L, a_v, a_omega = limited_command(0.0 * rho, -c.k_alpha * heading_error, robot,
                                                 xp)
        omega_R, omega_L = xp.where(aligning, a_R, omega_R), xp.where(aligning, a_L, omega_L)
        v, omega = xp.where(aligning, a_v, v), xp.where(aligning, a_omega, omega)
        valid = valid | aligning
    move = valid & xp.logical_not(at_goal)
    return {
        "v": xp.where(move, v, 0.0),
        "omega": xp.where(move, omega, 0.0),
        "omega_R": xp.where(move, omega_R, 0.0),
        "omega_L": xp.where(move, omega_L, 0.0),
        "at_goal": xp.as_float(at_goal),
        "aligning": xp.as_float(aligning),
        "invalid_input": xp.as_float(xp.logical_not(valid)),
    }


def lyapunov_path(pose, goal, controller: LyapunovControllerParams, robot: RobotParams, *,
                  dt: float = 0.05, max_time: float = 60.0) -> np.ndarray:
    """The (k, 2) positions the law drives the unicycle through from ``pose`` to ``goal``
    (Euler steps of ``dt``, the command held between them), until it is at the goal, turns in
    place onto its heading (``final_alignment``) or ``max_time`` runs out. The planner asks
    it whether the law's own arc onto the goal heading keeps clear of the walls."""
    x, y, theta = (float(value) for value in pose)
    goal = tuple(float(value) for value in goal)
    at_goal = aligning = 0.0
    out = [(x, y)]
    for _ in range(int(max_time / dt)):
        step = pose_control_step((x, y, theta), goal, at_goal, controller, robot, aligning,
                                 xp=FLOAT)
        at_goal, aligning = step["at_goal"], step["aligning"]
        if at_goal > 0.5 or aligning > 0.5:
            break
        v, omega = step["v"], step["omega"]
        x, y, theta = x + v * math.cos(theta) * dt, y + v * math.sin(theta) * dt, theta + omega * dt
        out.append((x, y))
    return np.asarray(out)
