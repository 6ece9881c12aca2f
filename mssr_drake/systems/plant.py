"""The differential-drive base: wheel speeds in, planar pose out (eq. 18).

The math is in plain functions, generic over the scalar type (float arrays,
AutoDiffXd, symbolic Expression), so that the same code runs in the
simulation, the vectorised analyses and Drake's AutoDiff/symbolic tools.
"""

import dataclasses as dc
import math

import numpy as np
import pydrake.math as drake_math
from pydrake.symbolic import MakeVectorVariable
from pydrake.systems.framework import BasicVector_, Diagram, DiagramBuilder, LeafSystem_
from pydrake.systems.primitives import Saturation, SymbolicVectorSystem
from pydrake.systems.scalar_conversion import TemplateSystem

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


def clip_wheel_speeds(omega_R, omega_L, *, max_wheel_speed):
    """Each motor saturates on its own at ±max_wheel_speed (what a motor does)."""
    if isinstance(omega_R, np.ndarray) and omega_R.dtype != object:
        return (np.clip(omega_R, -max_wheel_speed, max_wheel_speed),
                np.clip(omega_L, -max_wheel_speed, max_wheel_speed))
    return (_clip_scalar(omega_R, max_wheel_speed), _clip_scalar(omega_L, max_wheel_speed))


def _clip_scalar(x, limit):
    if isinstance(x, float):
        return min(max(x, -limit), limit)
    return drake_math.max(drake_math.min(x, limit), -limit)


def unicycle_derivatives(theta, v, omega):
    """Eq. 18: Ẋ = v cos θ, Ẏ = v sin θ, θ̇ = ω."""
    return v * np.cos(theta), v * np.sin(theta), omega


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
                                   wheels: "WheelGeometry | None" = None):
    """d/dt (x, y, θ) for wheel speed commands, after the motors' limits.

    ``pose`` is (..., 3); the wheel speeds broadcast against ``pose[..., 0]``.
    ``wheels`` are the actual wheels (default: the nominal ones).
    Returns (pose_dot, (ω_R, ω_L) actually turned at).
    """
    omega_R, omega_L = clip_wheel_speeds(omega_R, omega_L, max_wheel_speed=robot.max_wheel_speed)
    if wheels is None:
        v, omega = wheel_speeds_to_twist(
            omega_R, omega_L, wheel_radius=robot.wheel_radius, wheel_base=robot.wheel_base)
    else:  # v = (R_R ω_R + R_L ω_L)/2, ω = (R_R ω_R − R_L ω_L)/L
        v = (wheels.right_radius * omega_R + wheels.left_radius * omega_L) / 2
        omega = (wheels.right_radius * omega_R - wheels.left_radius * omega_L) / wheels.wheel_base
    xdot, ydot, thetadot = unicycle_derivatives(pose[..., 2], v, omega)
    return np.stack([xdot, ydot, np.broadcast_to(thetadot, np.shape(xdot))], axis=-1), (omega_R, omega_L)


@TemplateSystem.define("DifferentialDrivePlant_")
def DifferentialDrivePlant_(T):

    class Impl(LeafSystem_[T]):
        """A differential-drive base on a plane (eq. 18 with eq. 2's wheel model).

        .. pydrake_system::

            name: DifferentialDrivePlant
            input_ports:
            - wheel_speed_command
            output_ports:
            - pose
            - wheel_speed

        - ``wheel_speed_command``: (ω_R, ω_L) [rad/s], right and left.
        - ``pose``: (x [m], y [m], θ [rad]), the continuous state; θ is not
          wrapped (it is continuous), consumers wrap angles where they compare.
        - ``wheel_speed``: (ω_R, ω_L) the wheels actually turn at: the command
          clipped per wheel at ``robot.max_wheel_speed``.

        ``wheels`` (optional) are the actual wheel radii and base the robot
        drives with, when they differ from the nominal ``robot`` ones.

        Scalar types: float, AutoDiffXd and Expression, so that ``Linearize``,
        AutoDiff Jacobians and symbolic analysis run on this very system.
        """

        def _construct(self, robot: RobotParams = None, wheels: WheelGeometry = None,
                       converter=None):
            LeafSystem_[T].__init__(self, converter)
            self.robot = robot if robot is not None else RobotParams()
            self.wheels = wheels
            self._actual = wheels if wheels is not None else WheelGeometry.nominal(self.robot)
            pose_state = self.DeclareContinuousState(3)
            self._command = self.DeclareVectorInputPort("wheel_speed_command", 2)
            self._pose = self.DeclareStateOutputPort("pose", pose_state)
            self._wheel_speed = self.DeclareVectorOutputPort(
                "wheel_speed", BasicVector_[T](2), self._calc_wheel_speed,
                prerequisites_of_calc={self.input_port_ticket(self._command.get_index())})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.robot, other.wheels, converter=converter)

        def _wheel_command(self, context):
            command = self._command.Eval(context)
            # One sum is non-finite iff an entry is (NaN, ±inf, inf − inf), and
            # is cheaper than np.isfinite().all() on this hot path.
            if T is float and not math.isfinite(command[0] + command[1]):
                raise ValueError(
                    f"DifferentialDrivePlant: wheel_speed_command is not finite: {command}")
            return command

        def DoCalcTimeDerivatives(self, context, derivatives):
            if T is float:   # the same as differential_drive_derivatives, in scalars (hot path)
                omega_R, omega_L = self._command.Eval(context).tolist()
                if not math.isfinite(omega_R + omega_L):
                    self._wheel_command(context)          # raises, naming the command
                theta = context.get_continuous_state_vector().GetAtIndex(2)
                limit = self.robot.max_wheel_speed
                omega_R = min(max(omega_R, -limit), limit)
                omega_L = min(max(omega_L, -limit), limit)
                w = self._actual
                v = (w.right_radius * omega_R + w.left_radius * omega_L) / 2
                omega = (w.right_radius * omega_R - w.left_radius * omega_L) / w.wheel_base
                derivatives.SetFromVector([v * math.cos(theta), v * math.sin(theta), omega])
                return
            state = context.get_continuous_state_vector()
            command = self._wheel_command(context)
            pose = state.CopyToVector()
            pose_dot, _ = differential_drive_derivatives(pose, command[0], command[1], self.robot,
                                                         self.wheels)
            derivatives.get_mutable_vector().SetFromVector(pose_dot)

        def _calc_wheel_speed(self, context, output):
            command = self._wheel_command(context)
            omega_R, omega_L = clip_wheel_speeds(
                command[0], command[1], max_wheel_speed=self.robot.max_wheel_speed)
            output.SetFromVector(np.array([omega_R, omega_L]))

        def get_wheel_speed_command_input_port(self):
            return self._command

        def get_pose_output_port(self):
            return self._pose

        def get_wheel_speed_output_port(self):
            return self._wheel_speed

        def set_pose(self, context, pose):
            """Sets the state (x, y, θ) in this system's ``context``."""
            context.SetContinuousState(np.asarray(pose))

    return Impl


DifferentialDrivePlant = DifferentialDrivePlant_[None]


class CompiledDifferentialDrivePlant(Diagram):
    """:class:`DifferentialDrivePlant` evaluated in C++: the same ports, the same equations.

    .. pydrake_system::

        name: CompiledDifferentialDrivePlant
        input_ports:
        - wheel_speed_command
        output_ports:
        - pose
        - wheel_speed

    Its dynamics are a ``SymbolicVectorSystem`` whose expressions come from
    :func:`differential_drive_derivatives` applied to symbolic variables, its wheel-speed
    output a ``Saturation`` at the motors' limits, so a simulation does not call into Python at each of the integrator's
    derivative evaluations (three per step). The simulated station uses it; the
    analyses (AutoDiff, Linearize) use :class:`DifferentialDrivePlant`. A command that
    is not finite is not refused here: it makes the pose NaN, which the scanner refuses.
    """

    def __init__(self, robot: RobotParams = None, wheels: WheelGeometry = None):
        Diagram.__init__(self)
        self.robot = robot if robot is not None else RobotParams()
        self.wheels = wheels
        actual = wheels if wheels is not None else WheelGeometry.nominal(self.robot)
        x, u = MakeVectorVariable(3, "x"), MakeVectorVariable(2, "u")
        with np.errstate(invalid="ignore"):   # numpy's object loops check the FP flags
            pose_dot, _ = differential_drive_derivatives(x, u[0], u[1], self.robot, actual)
        builder = DiagramBuilder()
        self._dynamics = builder.AddNamedSystem("dynamics", SymbolicVectorSystem(
            state=x, input=u, dynamics=pose_dot, output=x))
        # the motors' limits, as clip_wheel_speeds
        limit = self.robot.max_wheel_speed
        motors = builder.AddNamedSystem("motors", Saturation([-limit, -limit], [limit, limit]))
        builder.ExportInput(self._dynamics.get_input_port(), "wheel_speed_command")
        builder.ConnectInput("wheel_speed_command", motors.get_input_port())
        builder.ExportOutput(self._dynamics.get_output_port(), "pose")
        builder.ExportOutput(motors.get_output_port(), "wheel_speed")
        builder.BuildInto(self)
        self.set_name("CompiledDifferentialDrivePlant")

    def get_wheel_speed_command_input_port(self):
        return self.GetInputPort("wheel_speed_command")

    def get_pose_output_port(self):
        return self.GetOutputPort("pose")

    def get_wheel_speed_output_port(self):
        return self.GetOutputPort("wheel_speed")

    def set_pose(self, context, pose):
        """Sets the state (x, y, θ) in this system's ``context``."""
        self.GetMutableSubsystemContext(self._dynamics, context).SetContinuousState(
            np.asarray(pose, float))
