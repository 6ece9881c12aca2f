"""The arbiter and the safety limits between the planners and the wheels (SPEC §8).

- the arbiter: the Lyapunov controller tracks the planner's reference poses;
  inside d_0 of an obstacle in view the potential field takes over (§4);
- velocity limits (the robot's v and ω, then its wheel speeds, as the
  controller's own) and acceleration limits (a slew per period);
- a stop zone: no forward motion while an obstacle is within ``stop_distance``
  ahead of the body in its width, and no more speed than stops the robot
  within what is left of its braking distance;
- a watchdog: a pose estimate or sensor that stopped coming (its latest older
  than ``watchdog_timeout``) ramps the speed to zero at the deceleration limit
  (and holds it there until it comes again).
"""

import math

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import BasicVector, LeafSystem

from mssr_drake.scenario import NavigationParams, RobotParams
from mssr_drake.systems.plant import twist_to_wheel_speeds, wheel_speeds_to_twist
from mssr_drake.systems.ports import eval_optional


def free_distance_ahead(pose, obstacles_W, *, half_width: float, front: float) -> float:
    """The distance [m] from the body's front to the nearest obstacle point in the strip of
    ``half_width`` ahead of it (inf if none). ``front``: the body's front from the base origin;
    a point beside the body (behind its front) is not ahead."""
    obstacles_W = np.asarray(obstacles_W, float).reshape(-1, 2)
    if not len(obstacles_W):
        return math.inf
    c, s = math.cos(pose[2]), math.sin(pose[2])
    rel = obstacles_W - (pose[0], pose[1])
    x = rel @ (c, s)
    y = rel @ (-s, c)
    x = x[(x > front) & (np.abs(y) <= half_width)]
    return x.min().item() - front if len(x) else math.inf


def limit_twist(v, omega, previous, dt, params: NavigationParams, robot: RobotParams):
    """(v, ω) within the robot's speed limits and ``params``' accelerations from ``previous``."""
    v = min(max(v, -robot.max_linear_speed), robot.max_linear_speed)
    omega = min(max(omega, -robot.max_angular_speed), robot.max_angular_speed)
    dv, dw = params.max_linear_acceleration * dt, params.max_angular_acceleration * dt
    v = min(max(v, previous[0] - dv), previous[0] + dv)
    omega = min(max(omega, previous[1] - dw), previous[1] + dw)
    return v, omega


class SafetyArbiter(LeafSystem):
    """Chooses the controller's or the potential field's command and makes it safe.

    .. pydrake_system::

        name: SafetyArbiter
        input_ports:
        - controller_twist
        - field_twist
        - field_status
        - pose
        - obstacles
        - estimate_time (optional)
        output_ports:
        - wheel_speed_command
        - twist_command
        - safety_status

    - ``controller_twist``: the Lyapunov controller's (v, ω); ``field_twist``
      and ``field_status`` the potential field's (active, distance, …, the
      times of its last laser frame and sonar echo).
    - ``pose``, ``obstacles``: the estimate and the sensed points, for the stop zone.
    - ``estimate_time``: the time the pose estimate is of (the EKF's), for the
      watchdog; left unconnected, only the sensors are watched.
    - ``wheel_speed_command`` (ω_R, ω_L), ``twist_command`` (v, ω): the command.
    - ``safety_status``: (source: 0 controller, 1 potential field; stop zone
      on; watchdog tripped; free distance ahead [m]).

    A periodic update every ``period`` holds the command (one period after
    its inputs: the explicit zero-order hold of the sampled stages).
    """

    def __init__(self, *, params: NavigationParams, robot: RobotParams, geometry, period: float,
                 watch_sensors: bool = True):
        LeafSystem.__init__(self)
        self.params, self.robot, self.period = params, robot, period
        # The stop zone: the strip the body sweeps going forward (its SDF's extent, 3 cm more
        # each side).
        self.half_width = geometry.half_width + 0.03
        self.front = geometry.front
        self.watch_sensors = watch_sensors
        self._controller = self.DeclareVectorInputPort("controller_twist", 2)
        self._field = self.DeclareVectorInputPort("field_twist", 2)
        self._field_status = self.DeclareVectorInputPort("field_status", 5)
        self._pose = self.DeclareVectorInputPort("pose", 3)
        self._obstacles = self.DeclareAbstractInputPort("obstacles", Value(np.zeros((0, 2))))
        self._estimate_time = self.DeclareVectorInputPort("estimate_time", 1)
        # twist (2), wheels (2), status (4)
        self._state = self.DeclareDiscreteState(np.array([0, 0, 0, 0, 0, 0, 0, np.inf]))
        ticket = {self.discrete_state_ticket(self._state)}
        self.DeclareVectorOutputPort("twist_command", BasicVector(2), lambda c, o: o.SetFromVector(
            c.get_discrete_state(self._state).value()[0:2]), prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("wheel_speed_command", BasicVector(2),
                                     lambda c, o: o.SetFromVector(
                                         c.get_discrete_state(self._state).value()[2:4]),
                                     prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("safety_status", BasicVector(4), lambda c, o: o.SetFromVector(
            c.get_discrete_state(self._state).value()[4:8]), prerequisites_of_calc=ticket)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)

    def _stale(self, context, status) -> bool:
        now = context.get_time()
        timeout = self.params.watchdog_timeout
        # A stream that has not started yet (the laser before its sweep) is not stale: it
        # is one that stopped that trips the watchdog.
        if self.watch_sensors:
            for t in (status[3], status[4]):
                if math.isfinite(t) and now - t > timeout:
                    return True
        estimate_time = eval_optional(self._estimate_time, context)
        if estimate_time is None:
            return False
        t = estimate_time[0].item()
        return math.isfinite(t) and now - t > timeout

    def _update(self, context, discrete_state):
        # Python floats throughout (numpy scalars are slow in scalar arithmetic).
        previous = context.get_discrete_state(self._state).value()[0:2].tolist()
        status = self._field_status.Eval(context).tolist()
        field_active = status[0] > 0.5
        v, omega = (self._field if field_active else self._controller).Eval(context).tolist()
        if not (math.isfinite(v) and math.isfinite(omega)):
            v, omega = 0.0, 0.0
        pose = self._pose.Eval(context).tolist()
        free = free_distance_ahead(pose, self._obstacles.Eval(context),
                                   half_width=self.half_width, front=self.front)
        stop_zone = free < self.params.stop_distance
        if v > 0:
            if stop_zone:
                v = 0.0
            else:   # slow enough to stop within the free distance that is left
                room = max(0.0, free - self.params.stop_distance)
                v = min(v, math.sqrt(2 * self.params.max_linear_acceleration * room))
        stale = self._stale(context, status)
        if stale:
            v, omega = 0.0, 0.0
        v, omega = limit_twist(v, omega, previous, self.period, self.params, self.robot)
        wR, wL = twist_to_wheel_speeds(v, omega, wheel_radius=self.robot.wheel_radius,
                                       wheel_base=self.robot.wheel_base)
        scale = max(abs(wR), abs(wL)) / self.robot.max_wheel_speed
        if scale > 1:        # one factor for both wheels: the path's curvature is kept
            wR, wL = wR / scale, wL / scale
        v, omega = wheel_speeds_to_twist(wR, wL, wheel_radius=self.robot.wheel_radius,
                                         wheel_base=self.robot.wheel_base)
        discrete_state.get_mutable_vector(self._state).SetFromVector(
            [v, omega, wR, wL, float(field_active), float(stop_zone), float(stale),
             min(free, 1e6)])
