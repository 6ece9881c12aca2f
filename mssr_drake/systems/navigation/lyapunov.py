"""The Lyapunov-function pose controller of §5 as a LeafSystem (eq. 17–20).

The law is :mod:`mssr_drake.systems.navigation.lyapunov_math`; this system feeds it
the pose and the goal at every update and holds the command it gives. It is a
``TemplateSystem`` over float and AutoDiffXd, and both run the one
:func:`~mssr_drake.systems.navigation.lyapunov_math.pose_control_step` (on Python
floats, and on AutoDiffXd), so that ``Linearize`` and AutoDiff Jacobians
differentiate the law that runs.
"""

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from mssr_drake.messages import ControllerStatus
from mssr_drake.numeric import AUTODIFF, FLOAT
from mssr_drake.scenario import LyapunovControllerParams, RobotParams
from mssr_drake.systems.navigation.lyapunov_math import pose_control_step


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
        - ``status``: a :class:`~mssr_drake.messages.ControllerStatus` vector
          (at_goal, invalid_input, time_goal_reached, aligning): the flags are 0
          or 1; the time is that of the update that first found the goal reached
          (NaN while it is not); aligning: turning in place onto the goal heading
          (``controller.final_alignment``). A pose or goal that is not finite gives
          a zero command and ``invalid_input = 1``, never a NaN command.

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
            self._status_state = self.DeclareDiscreteState(
                np.array(ControllerStatus(at_goal=0.0, invalid_input=0.0,
                                          time_goal_reached=np.nan, aligning=0.0)))
            self._wheel_output = self.DeclareStateOutputPort("wheel_speed_command",
                                                             self._wheel_state)
            self._twist_output = self.DeclareStateOutputPort("twist_command", self._twist_state)
            self._status_output = self.DeclareStateOutputPort("status", self._status_state)
            self.DeclarePeriodicDiscreteUpdateEvent(
                period_sec=self.controller.update_period, offset_sec=0.0, update=self._update)
            # So that the held command is the law's from t = 0 on, not a zero default.
            self.DeclareInitializationDiscreteUpdateEvent(update=self._update)
            # The law's namespace for this scalar type: Python floats, or AutoDiffXd.
            self._xp = FLOAT if T is float else AUTODIFF

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.controller, other.robot, converter=converter)

        def _update(self, context, discrete_state):
            status = context.get_discrete_state(self._status_state).CopyToVector()
            pose, goal = self._pose.Eval(context), self._goal.Eval(context)
            if T is float:
                pose, goal, status = pose.tolist(), goal.tolist(), status.tolist()
                now = context.get_time()
            else:
                status = [e.value() for e in status]
                now = context.get_time().value()
            before = ControllerStatus(*status)
            step = pose_control_step(pose, goal, before.at_goal, self.controller, self.robot,
                                     before.aligning, xp=self._xp)
            if step["at_goal"] > 0.5:
                time_reached = before.time_goal_reached if before.at_goal > 0.5 else now
            else:
                time_reached = np.nan
            values = ((self._wheel_state, [step["omega_R"], step["omega_L"]]),
                      (self._twist_state, [step["v"], step["omega"]]),
                      (self._status_state, ControllerStatus(
                          at_goal=step["at_goal"], invalid_input=step["invalid_input"],
                          time_goal_reached=time_reached, aligning=step["aligning"])))
            for index, value in values:
                if T is not float:
                    value = np.array([v if isinstance(v, AutoDiffXd) else AutoDiffXd(v)
                                      for v in value])
                discrete_state.get_mutable_vector(index).SetFromVector(value)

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
