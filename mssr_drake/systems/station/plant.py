"""The simulated differential-drive base: wheel speeds in, planar pose out (eq. 18).

The equations are :mod:`mssr_drake.kinematics`, generic over the scalar type, so
that the same code runs in the simulation, the vectorised analyses and Drake's
AutoDiff/symbolic tools: :class:`DifferentialDrivePlant` evaluates them in Python
(for ``Linearize`` and AutoDiff Jacobians), :class:`CompiledDifferentialDrivePlant`
has Drake evaluate them in C++ (the simulated station's plant).
"""

import math

import numpy as np
from pydrake.symbolic import MakeVectorVariable
from pydrake.systems.framework import BasicVector_, Diagram, DiagramBuilder, LeafSystem_
from pydrake.systems.primitives import Saturation, SymbolicVectorSystem
from pydrake.systems.scalar_conversion import TemplateSystem

from mssr_drake.errors import SignalError
from mssr_drake.kinematics import WheelGeometry, clip_wheel_speeds, differential_drive_derivatives
from mssr_drake.scenario import RobotParams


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
            # One sum is non-finite iff an entry is (NaN, ±inf, inf − inf).
            if T is float and not math.isfinite(command[0] + command[1]):
                raise SignalError(
                    f"DifferentialDrivePlant: wheel_speed_command is not finite: {command}")
            return command

        def DoCalcTimeDerivatives(self, context, derivatives):
            command = self._wheel_command(context)
            pose = context.get_continuous_state_vector().CopyToVector()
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
    output a ``Saturation`` at the motors' limits, so a simulation does not call into
    Python at each of the integrator's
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
