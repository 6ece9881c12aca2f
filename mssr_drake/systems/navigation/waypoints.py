"""The reference poses O₁, O₂, … that the Lyapunov controller drives between (§5)."""

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem


class WaypointSequencer(LeafSystem):
    """Feeds the controller one waypoint after another.

    .. pydrake_system::

        name: WaypointSequencer
        input_ports:
        - pose
        output_ports:
        - goal_pose
        - waypoint_index

    It moves on to the next waypoint once the pose is within ``tolerance`` [m]
    of the current one (the intermediate ones are passed through, their
    headings only shaping the path); the last one is the goal, which the
    controller's own tolerance ends at.
    """

    def __init__(self, *, waypoints, tolerance: float, period: float):
        LeafSystem.__init__(self)
        self.waypoints = np.asarray(waypoints, float).reshape(-1, 3)
        if self.waypoints.shape[0] == 0:
            raise ValueError("WaypointSequencer: no waypoints")
        self.tolerance = tolerance
        self._pose = self.DeclareVectorInputPort("pose", 3)
        self._index = self.DeclareDiscreteState(1)
        self.DeclareVectorOutputPort(
            "goal_pose", BasicVector(3),
            lambda context, out: out.SetFromVector(self.waypoints[self._current(context)]),
            prerequisites_of_calc={self.discrete_state_ticket(self._index)})
        self.DeclareStateOutputPort("waypoint_index", self._index)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)

    def _current(self, context) -> int:
        return int(context.get_discrete_state(self._index).GetAtIndex(0))

    def _update(self, context, discrete_state):
        k = self._current(context)
        pose = np.asarray(self._pose.Eval(context))
        last = self.waypoints.shape[0] - 1
        if k < last and np.all(np.isfinite(pose)) and \
                np.hypot(*(pose[:2] - self.waypoints[k, :2])) < self.tolerance:
            discrete_state.get_mutable_vector(self._index).SetAtIndex(0, k + 1)
