"""The Lyapunov-function pose controller of §5 (eq. 17–20, after Aicardi et al. 1995).

The law, as the project uses it (SPEC §7: the printed ``/ρ`` is dropped)::

    V = ρ²/2 + (α² + h φ²)/2
    v = k_v ρ cos α
    ω = k_α α + k_v (cos α sin α / α)(α + h φ)

so that along eq. 19, V̇ = −k_v ρ² cos²α − k_α α² ≤ 0.

Limits are applied by scaling v and ω by one factor s ∈ (0, 1]. The path's
curvature ω/v is unchanged, and since V̇ is linear in (v, ω) (eq. 19),
V̇(s v, s ω) = s V̇(v, ω) ≤ 0: saturation slows the robot down along the same
Lyapunov-decreasing direction. The stability analysis proves it symbolically.

The math is plain vectorised numpy over arrays of shape (...,), generic enough
to run on AutoDiffXd (and, for the law itself, on symbolic Expression).
"""

import math

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.symbolic import Expression
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from mssr_drake.scenario import LyapunovControllerParams, RobotParams
from mssr_drake.systems.plant import twist_to_wheel_speeds

# Below this |α| [rad], sin α/α is evaluated by its Taylor series for the
# scalar types that numpy's sinc does not cover.
_SINC_TAYLOR_BELOW = 1e-4


def _is_float_array(x) -> bool:
    return isinstance(x, (float, int, np.floating)) or (
        isinstance(x, np.ndarray) and x.dtype != object)


_TWO_PI = 2 * math.pi


def wrap_angle(angle):
    """Wraps to (−π, π]; generic over float arrays, AutoDiffXd and Expression."""
    if isinstance(angle, float):     # the scalar hot path: Python's % is np.mod's rule
        return math.pi - (math.pi - angle) % _TWO_PI
    if _is_float_array(angle):
        wrapped = np.asarray(np.pi - np.mod(np.pi - np.asarray(angle, dtype=float), 2 * np.pi))
        return wrapped if wrapped.ndim else float(wrapped)
    return np.arctan2(np.sin(angle), np.cos(angle))


def _values(x):
    """Float values of a float or AutoDiffXd array (for comparisons and flags)."""
    x = np.asarray(x)
    if x.dtype != object:
        return x
    return np.vectorize(lambda e: e.value() if isinstance(e, AutoDiffXd) else float(e),
                        otypes=[float])(x)


def _is_symbolic(x) -> bool:
    if isinstance(x, np.ndarray):
        return x.dtype == object and x.size > 0 and isinstance(x.flat[0], Expression)
    return isinstance(x, Expression)


def sin_over_x(x):
    """sin(x)/x with the removable singularity at 0 removed (= 1 there)."""
    if isinstance(x, float):         # the scalar hot path
        return math.sin(x) / x if x != 0.0 else 1.0
    if _is_float_array(x):
        result = np.sinc(np.asarray(x, dtype=float) / np.pi)
        return result if result.ndim else float(result)
    if isinstance(x, np.ndarray):
        return np.array([sin_over_x(xi) for xi in x.flat], dtype=object).reshape(x.shape)
    if isinstance(x, Expression):
        return np.sin(x) / x
    if abs(x.value() if isinstance(x, AutoDiffXd) else x) < _SINC_TAYLOR_BELOW:
        x2 = x * x
        return 1 - x2 / 6 + x2 * x2 / 120
    return np.sin(x) / x


#: Below this ρ [m] the bearing atan2(Y₂−Y, X₂−X) is undefined (atan2(0, 0));
#: it is taken as θ₂ there, so φ = 0, α = θ₂ − θ, and the law turns the
#: robot in place onto the goal heading (V = α²/2 then decreases).
RHO_UNDEFINED_BEARING = 1e-9


def navigation_variables(pose, goal):
    """Eq. 17: (ρ, α, φ) of ``pose`` (..., 3) relative to ``goal`` (..., 3).

    ρ = √((X₂−X)² + (Y₂−Y)²), α = atan2(Y₂−Y, X₂−X) − θ, φ = atan2(Y₂−Y, X₂−X) − θ₂,
    the angles wrapped to (−π, π]. At the goal's position (ρ below
    :data:`RHO_UNDEFINED_BEARING`) the bearing is taken as θ₂.
    """
    pose = np.asarray(pose)
    goal = np.asarray(goal)
    dx = goal[..., 0] - pose[..., 0]
    dy = goal[..., 1] - pose[..., 1]
    rho = np.sqrt(dx * dx + dy * dy)
    bearing = np.arctan2(dy, dx)
    if not _is_symbolic(rho):
        undefined = _values(rho) <= RHO_UNDEFINED_BEARING
        if np.any(undefined):
            bearing = np.where(undefined, goal[..., 2], bearing)
    alpha = wrap_angle(bearing - pose[..., 2])
    phi = wrap_angle(bearing - goal[..., 2])
    return rho, alpha, phi


def lyapunov_function(rho, alpha, phi, *, h):
    """Eq. 20: V = ρ²/2 + (α² + h φ²)/2."""
    return rho * rho / 2 + (alpha * alpha + h * phi * phi) / 2


def lyapunov_command(rho, alpha, phi, *, k_v, k_alpha, h, law="corrected"):
    """Eq. 20: the unsaturated (v, ω).

    ``law="as_printed"`` keeps the paper's ``/ρ`` on the cross term (SPEC §7),
    for which V̇ is not sign-definite; it exists only for the analysis.
    """
    if law == "corrected" and isinstance(alpha, float) and isinstance(phi, float):
        cos_alpha = math.cos(alpha)  # the scalar hot path: the same arithmetic, in floats
        cross = k_v * cos_alpha * sin_over_x(alpha) * (alpha + h * phi)
        return k_v * rho * cos_alpha, k_alpha * alpha + cross
    cos_alpha = np.cos(alpha)
    v = k_v * rho * cos_alpha
    cross = k_v * cos_alpha * sin_over_x(alpha) * (alpha + h * phi)
    if law == "as_printed":
        cross = cross / rho
    elif law != "corrected":
        raise ValueError(f"lyapunov_command: unknown law {law!r}")
    omega = k_alpha * alpha + cross
    return v, omega


def navigation_dynamics(rho, alpha, phi, v, omega):
    """Eq. 19: (ρ̇, α̇, φ̇) for the unicycle at (ρ, α, φ) driven by (v, ω)."""
    sin_alpha_over_rho = np.sin(alpha) / rho
    return -v * np.cos(alpha), -omega + v * sin_alpha_over_rho, v * sin_alpha_over_rho


def lyapunov_derivative(rho, alpha, phi, v, omega, *, h):
    """V̇ = ρ ρ̇ + α α̇ + h φ φ̇ along eq. 19 for the command (v, ω)."""
    rho_dot, alpha_dot, phi_dot = navigation_dynamics(rho, alpha, phi, v, omega)
    return rho * rho_dot + alpha * alpha_dot + h * phi * phi_dot


def _maximum(a, b):
    if _is_float_array(a) and _is_float_array(b):
        return np.maximum(a, b)
    return a if a >= b else b  # AutoDiffXd scalars


def uniform_scale(*ratios):
    """The one factor s = 1 / max(1, r₁, r₂, …) that brings every |x|/limit ratio to ≤ 1."""
    largest = 1.0
    for ratio in ratios:
        largest = _maximum(largest, ratio)
    return 1.0 / largest


def saturate_uniformly(v, omega, *, max_linear_speed, max_angular_speed):
    """Scales (v, ω) by one factor so |v| ≤ v_max and |ω| ≤ ω_max.

    Returns (s v, s ω, s). One factor keeps the curvature ω/v and keeps
    V̇ ≤ 0 (V̇ is linear in (v, ω)).
    """
    s = uniform_scale(abs(v) / max_linear_speed, abs(omega) / max_angular_speed)
    return s * v, s * omega, s


def wheel_speed_command(v, omega, robot: RobotParams):
    """(v, ω) -> (ω_R, ω_L) with one scale factor for the wheel-speed limit.

    Scaling both wheels by the same factor scales (v, ω) by it too, so this is
    the same Lyapunov-preserving saturation as :func:`saturate_uniformly`.
    Returns (ω_R, ω_L, v, ω) after the scaling.
    """
    omega_R, omega_L = twist_to_wheel_speeds(
        v, omega, wheel_radius=robot.wheel_radius, wheel_base=robot.wheel_base)
    s = uniform_scale(abs(omega_R) / robot.max_wheel_speed, abs(omega_L) / robot.max_wheel_speed)
    return s * omega_R, s * omega_L, s * v, s * omega


def limited_command(pose, goal, controller: LyapunovControllerParams, robot: RobotParams):
    """Eq. 17 then eq. 20, then the speed and wheel-speed limits (uniform scaling).

    Generic over the scalar type; no tolerance logic. Returns
    (ρ, heading error θ − θ₂, ω_R, ω_L, v, ω).
    """
    rho, alpha, phi = navigation_variables(pose, goal)
    heading_error = wrap_angle(pose[..., 2] - goal[..., 2])
    v, omega = lyapunov_command(rho, alpha, phi, k_v=controller.k_v,
                                k_alpha=controller.k_alpha, h=controller.h, law=controller.law)
    v, omega, _ = saturate_uniformly(v, omega, max_linear_speed=robot.max_linear_speed,
                                     max_angular_speed=robot.max_angular_speed)
    omega_R, omega_L, v, omega = wheel_speed_command(v, omega, robot)
    return rho, heading_error, omega_R, omega_L, v, omega


def goal_reached(rho, heading_error, at_goal_before, controller: LyapunovControllerParams):
    """Inside both tolerances; once there, inside twice them (hysteresis)."""
    widen = np.where(np.asarray(at_goal_before) > 0.5, 2.0, 1.0)
    return ((rho < controller.position_tolerance * widen)
            & (np.abs(heading_error) < np.radians(controller.heading_tolerance_deg) * widen))


def alignment_command(heading_error, controller: LyapunovControllerParams, robot: RobotParams):
    """Turning in place onto the goal heading: v = 0, ω = −k_α (θ − θ₂), within the limits."""
    v = np.zeros_like(np.asarray(heading_error, dtype=float))
    v, omega, _ = saturate_uniformly(v, -controller.k_alpha * heading_error,
                                     max_linear_speed=robot.max_linear_speed,
                                     max_angular_speed=robot.max_angular_speed)
    omega_R, omega_L, v, omega = wheel_speed_command(v, omega, robot)
    return omega_R, omega_L, v, omega


def pose_control_step(pose, goal, at_goal_before, controller: LyapunovControllerParams,
                      robot: RobotParams, aligning_before=0.0):
    """One update of the pose controller, vectorised over (..., 3) float poses.

    Returns a dict of arrays: ``v``, ``omega`` (after every limit),
    ``omega_R``, ``omega_L``, ``at_goal`` and ``aligning`` (1.0 or 0.0) and
    ``invalid_input`` (1.0 where the pose or the goal was not finite, or the
    law gave no finite command, as the printed law does at ρ = 0: the command
    is then zero).

    The controller stops (zero command) once both the position and the
    heading error are inside their tolerances, and, having stopped, stays
    stopped until either error exceeds twice its tolerance (hysteresis, so
    that it does not chatter at the boundary). With
    ``controller.final_alignment``, once inside the position tolerance (and
    until twice it) but not yet the heading's, it turns in place onto the goal
    heading instead of following eq. 20, whose α and φ are ill-defined there:
    a pose estimate that jitters by millimetres would make eq. 20 turn the
    robot without end (see the stability analysis, f).
    """
    pose = np.asarray(pose, dtype=float)
    goal = np.asarray(goal, dtype=float)
    finite = np.all(np.isfinite(pose), axis=-1) & np.all(np.isfinite(goal), axis=-1)
    pose = np.where(finite[..., None], pose, 0.0)
    goal = np.where(finite[..., None], goal, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        rho, heading_error, omega_R, omega_L, v, omega = limited_command(pose, goal, controller, robot)
    valid = finite & np.isfinite(omega_R) & np.isfinite(omega_L)
    at_goal = goal_reached(rho, heading_error, at_goal_before, controller) & valid
    aligning = np.zeros_like(at_goal)
    if controller.final_alignment:
        near = (np.asarray(at_goal_before) > 0.5) | (np.asarray(aligning_before) > 0.5)
        inside = rho < controller.position_tolerance * np.where(near, 2.0, 1.0)
        aligning = inside & ~at_goal & finite
        if np.any(aligning):
            a_R, a_L, a_v, a_omega = alignment_command(heading_error, controller, robot)
            omega_R, omega_L = np.where(aligning, a_R, omega_R), np.where(aligning, a_L, omega_L)
            v, omega = np.where(aligning, a_v, v), np.where(aligning, a_omega, omega)
            valid = valid | aligning
    move = valid & ~at_goal
    return {
        "v": np.where(move, v, 0.0),
        "omega": np.where(move, omega, 0.0),
        "omega_R": np.where(move, omega_R, 0.0),
        "omega_L": np.where(move, omega_L, 0.0),
        "at_goal": at_goal.astype(float),
        "aligning": aligning.astype(float),
        "invalid_input": (~valid).astype(float),
    }


def _pose_control_step_scalar(pose, goal, at_goal_before, controller, robot,
                              aligning_before=0.0):
    """:func:`pose_control_step` for one float pose, in Python scalars (the controller's
    hot path in a simulation; a test holds it equal to the vectorised one)."""
    x, y, theta = (float(v) for v in pose)
    gx, gy, gtheta = (float(v) for v in goal)
    zero = {"v": 0.0, "omega": 0.0, "omega_R": 0.0, "omega_L": 0.0, "at_goal": 0.0,
            "aligning": 0.0, "invalid_input": 1.0}
    if not all(math.isfinite(v) for v in (x, y, theta, gx, gy, gtheta)):
        return zero
    dx, dy = gx - x, gy - y
    rho = math.sqrt(dx * dx + dy * dy)
    bearing = gtheta if rho <= RHO_UNDEFINED_BEARING else math.atan2(dy, dx)
    alpha, phi = wrap_angle(bearing - theta), wrap_angle(bearing - gtheta)
    heading_error = wrap_angle(theta - gtheta)
    c = controller
    if c.law == "corrected":
        v, omega = lyapunov_command(rho, alpha, phi, k_v=c.k_v, k_alpha=c.k_alpha, h=c.h)
    else:
        with np.errstate(divide="ignore", invalid="ignore"):
            v, omega = lyapunov_command(rho, alpha, phi, k_v=c.k_v, k_alpha=c.k_alpha, h=c.h,
                                        law=c.law)
    v, omega = float(v), float(omega)

    def limits(v, omega):
        s = 1.0 / max(1.0, abs(v) / robot.max_linear_speed, abs(omega) / robot.max_angular_speed)
        v, omega = s * v, s * omega
        w_R = (v + omega * robot.wheel_base / 2) / robot.wheel_radius
        w_L = (v - omega * robot.wheel_base / 2) / robot.wheel_radius
        s = 1.0 / max(1.0, abs(w_R) / robot.max_wheel_speed, abs(w_L) / robot.max_wheel_speed)
        return s * w_R, s * w_L, s * v, s * omega

    omega_R, omega_L, v, omega = limits(v, omega) if math.isfinite(v) and math.isfinite(omega) \
        else (math.nan, math.nan, math.nan, math.nan)
    valid = math.isfinite(omega_R) and math.isfinite(omega_L)
    widen = 2.0 if at_goal_before > 0.5 else 1.0
    at_goal = valid and rho < c.position_tolerance * widen \
        and abs(heading_error) < math.radians(c.heading_tolerance_deg) * widen
    aligning = False
    if c.final_alignment:
        near = at_goal_before > 0.5 or aligning_before > 0.5
        aligning = rho < c.position_tolerance * (2.0 if near else 1.0) and not at_goal
        if aligning:
            omega_R, omega_L, v, omega = limits(0.0, -c.k_alpha * heading_error)
            valid = True
    if not valid or at_goal:
        v = omega = omega_R = omega_L = 0.0
    return {"v": v, "omega": omega, "omega_R": omega_R, "omega_L": omega_L,
            "at_goal": float(at_goal), "aligning": float(aligning),
            "invalid_input": float(not valid)}


def _pose_control_step_autodiff(pose, goal, at_goal_before, controller, robot,
                                aligning_before=0.0):
    """:func:`pose_control_step` for one AutoDiffXd pose (the derivatives flow through)."""
    values = np.array([[e.value() for e in pose], [e.value() for e in goal]])
    zero = AutoDiffXd(0.0)
    if not np.all(np.isfinite(values)):
        return {"v": zero, "omega": zero, "omega_R": zero, "omega_L": zero,
                "at_goal": 0.0, "aligning": 0.0, "invalid_input": 1.0}
    rho, heading_error, omega_R, omega_L, v, omega = limited_command(pose, goal, controller, robot)
    at_goal = bool(goal_reached(rho.value(), heading_error.value(), at_goal_before, controller))
    near = at_goal_before > 0.5 or aligning_before > 0.5
    aligning = (controller.final_alignment and not at_goal
                and rho.value() < controller.position_tolerance * (2.0 if near else 1.0))
    if aligning:
        omega = -controller.k_alpha * heading_error
        if abs(omega.value()) > robot.max_angular_speed:
            omega = omega * (robot.max_angular_speed / abs(omega.value()))
        omega_R, omega_L, v, omega = wheel_speed_command(zero, omega, robot)
    if at_goal:
        v = omega = omega_R = omega_L = zero
    return {"v": v, "omega": omega, "omega_R": omega_R, "omega_L": omega_L,
            "aligning": float(aligning),
            "at_goal": float(at_goal), "invalid_input": 0.0}


@TemplateSystem.define("LyapunovPoseController_", T_list=[float, AutoDiffXd])
def LyapunovPoseController_(T):

    class Impl(LeafSystem_[T]):
        """Drives the robot to a goal pose with the Lyapunov law of eq. 20.

        .. pydrake_system::

            name: LyapunovPoseController
            input_ports:
            - pose
            - goal_pose
            output_ports:
            - wheel_speed_command
            - twist_command
            - status

        - ``pose``: (x, y, θ), the pose estimate it is fed (any θ, wrapped here).
        - ``goal_pose``: (x₂, y₂, θ₂) of the reference pose O₂.
        - ``wheel_speed_command``: (ω_R, ω_L) [rad/s] for the base.
        - ``twist_command``: (v [m/s], ω [rad/s]), the same command.
        - ``status``: (at_goal, invalid_input, time_goal_reached, aligning):
          the flags are 0 or 1; the time is that of the update that first
          found the goal reached (NaN while it is not); aligning: turning in
          place onto the goal heading (``controller.final_alignment``). A pose or goal that is not
          finite gives a zero command and ``invalid_input = 1``, never a NaN
          command.

        A discrete periodic update every ``controller.update_period`` computes
        the command and holds it in state (the zero-order hold is explicit).
        """

        def _construct(self, controller: LyapunovControllerParams = None,
                       robot: RobotParams = None, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self.controller = controller if controller is not None else LyapunovControllerParams()
            self.robot = robot if robot is not None else RobotParams()
            self._pose = self.DeclareVectorInputPort("pose", 3)
            self._goal = self.DeclareVectorInputPort("goal_pose", 3)
            self._wheel_state = self.DeclareDiscreteState(2)
            self._twist_state = self.DeclareDiscreteState(2)
            self._status_state = self.DeclareDiscreteState(np.array([0.0, 0.0, np.nan, 0.0]))
            self._wheel_output = self.DeclareStateOutputPort("wheel_speed_command", self._wheel_state)
            self._twist_output = self.DeclareStateOutputPort("twist_command", self._twist_state)
            self._status_output = self.DeclareStateOutputPort("status", self._status_state)
            self.DeclarePeriodicDiscreteUpdateEvent(
                period_sec=self.controller.update_period, offset_sec=0.0, update=self._update)
            # So that the held command is the law's from t = 0 on, not a zero default.
            self.DeclareInitializationDiscreteUpdateEvent(update=self._update)
            self._step = _pose_control_step_scalar if T is float else _pose_control_step_autodiff
            self._dtype = float if T is float else object

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.controller, other.robot, converter=converter)

        def _update(self, context, discrete_state):
            status = context.get_discrete_state(self._status_state).CopyToVector()
            if T is not float:
                status = np.array([e.value() for e in status])
            at_goal_before = status[0]
            pose, goal = self._pose.Eval(context), self._goal.Eval(context)
            if T is float:
                pose, goal, at_goal_before = pose.tolist(), goal.tolist(), float(at_goal_before)
                status = status.tolist()
            step = self._step(pose, goal, at_goal_before, self.controller, self.robot,
                              status[3])
            if step["at_goal"] > 0.5:
                now = context.get_time() if T is float else context.get_time().value()
                time_reached = status[2] if at_goal_before > 0.5 else now
            else:
                time_reached = np.nan
            if T is float:
                discrete_state.get_mutable_vector(self._wheel_state).SetFromVector(
                    [step["omega_R"], step["omega_L"]])
                discrete_state.get_mutable_vector(self._twist_state).SetFromVector(
                    [step["v"], step["omega"]])
                discrete_state.get_mutable_vector(self._status_state).SetFromVector(
                    [step["at_goal"], step["invalid_input"], time_reached, step["aligning"]])
                return
            discrete_state.get_mutable_vector(self._wheel_state).SetFromVector(
                np.array([step["omega_R"], step["omega_L"]], dtype=self._dtype))
            discrete_state.get_mutable_vector(self._twist_state).SetFromVector(
                np.array([step["v"], step["omega"]], dtype=self._dtype))
            discrete_state.get_mutable_vector(self._status_state).SetFromVector(
                np.array([step["at_goal"], step["invalid_input"], time_reached, step["aligning"]],
                         dtype=self._dtype))

        def get_pose_input_port(self):
            return self._pose

        def get_goal_pose_input_port(self):
            return self._goal

        def get_wheel_speed_command_output_port(self):
            return self._wheel_output

        def get_twist_command_output_port(self):
            return self._twist_output

        def get_status_output_port(self):
            return self._status_output

    return Impl


LyapunovPoseController = LyapunovPoseController_[None]
