"""Wheel odometry: the base's pose from its wheel speeds (eq. 2), the real robot's
``base.pose_measured``.

The simulated station measures the pose (the truth with the bounded noise of eq.
21–22); a real base has only its encoders, and the hardware station integrates them
with this system.
"""

import math

import numpy as np
from pydrake.systems.framework import LeafSystem

from mssr_drake.kinematics import odometry_arc
from mssr_drake.numeric import FLOAT, wrap_angle


class WheelOdometry(LeafSystem):
    """The base's pose from its wheel speeds (eq. 2), integrated every ``period``.

    .. pydrake_system::

        name: WheelOdometry
        input_ports:
        - wheel_speed
        output_ports:
        - pose

    - ``wheel_speed``: the measured (ω_R, ω_L) [rad/s]; a sample that is not finite
      is skipped (the pose stays).
    - ``pose``: (x, y, θ) from ``initial_pose`` on, θ wrapped to (−π, π], on the
      nominal wheels of ``robot``.
    """

    def __init__(self, *, robot, period: float, initial_pose):
        LeafSystem.__init__(self)
        self.robot, self.period = robot, period
        self._speeds = self.DeclareVectorInputPort("wheel_speed", 2)
        self._pose = self.DeclareDiscreteState(np.asarray(initial_pose, float))
        self.DeclareStateOutputPort("pose", self._pose)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)

    def _update(self, context, discrete_state):
        omega_R, omega_L = self._speeds.Eval(context).tolist()
        if not math.isfinite(omega_R + omega_L):
            return
        r = self.robot
        (x, y, theta), _ = odometry_arc(context.get_discrete_state(self._pose).value().tolist(),
                                        omega_R, omega_L, self.period, r.wheel_radius,
                                        r.wheel_radius, r.wheel_base)
        discrete_state.get_mutable_vector(self._pose).SetFromVector(
            [x, y, wrap_angle(theta, FLOAT)])
