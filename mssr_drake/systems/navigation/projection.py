"""The 3D → 2D navigation map of §2.2 (fig. 4–5) as a LeafSystem: the HeightBandProjector.

It takes in each new frame of the scanner and adds it to the map and the cloud;
the math (frames → cloud → height band → grid) is
:mod:`mssr_drake.systems.navigation.projection_math`, the grid and the cloud are
:mod:`mssr_drake.messages`.
"""

import dataclasses as dc
import math

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import LeafSystem

from mssr_drake.copying import CheapCopy, freeze
from mssr_drake.errors import SignalError
from mssr_drake.messages import TRACKING, LaserScan, LocalizationStatus, OccupancyGrid, PointCloud
from mssr_drake.numeric import interpolate_poses
from mssr_drake.scenario import MapParams
from mssr_drake.systems.navigation.projection_math import integrate_frame
from mssr_drake.systems.ports import eval_optional
from mssr_drake.world import RobotGeometry


@dc.dataclass
class _ProjectorState(CheapCopy):
    grid: OccupancyGrid
    cloud: PointCloud
    last_frame: int = -1
    # rows (t, x, y, θ) of the pose at the last three updates (frozen: Drake's copies of
    # the state share it)
    history: np.ndarray = dc.field(default_factory=lambda: np.zeros((0, 4)))
    # the localizer's relocalizations seen (a relocalization starts the map again), and the
    # planner's clearings (each forgets what the sensors drew round the robot)
    relocalizations: int = 0
    clearings: int = 0


#: A clearing the planner asks for forgets the sensors' returns this near the robot [m]: all
#: of them, the known map's walls kept — as Nav2's recovery clears its whole global costmap
#: when the planner finds no way (a person's trace across a door mouth 7.5 m up a corridor,
#: seen from afar where no beam from the robot passes its cells again, closed the way; it
#: lay beyond the 3 m cleared before).
CLEAR_RADIUS = math.inf


class HeightBandProjector(LeafSystem):
    """Builds the 2D navigation map from the scanner's frames (§2.2).

    .. pydrake_system::

        name: HeightBandProjector
        input_ports:
        - scan
        - pose
        - localization_status (optional)
        - planner (optional)
        output_ports:
        - occupancy_grid
        - point_cloud

    - ``scan``: the scanner's :class:`LaserScan` (abstract).
    - ``pose``: the robot's (x, y, θ) — the estimate on the robot, the truth
      or a measurement in simulation — at this system's update times; each
      beam's pose is interpolated at its own time.
    - ``localization_status``: the map localizer's
      :class:`~mssr_drake.messages.LocalizationStatus`, where there is one: no frame goes into
      the map while it is not tracking (a pose it does not have would draw walls where there
      are none), and each relocalization starts the map again from ``grid`` (the known map:
      what was drawn before it may have been drawn at a wrong pose, as Nav2 clears its
      costmaps).
    - ``planner``: the planner's :class:`~mssr_drake.messages.PlannerState`, where there is
      one: each clearing it asks for (``clearings``: a way waited for long) forgets all the
      sensors' returns (CLEAR_RADIUS; the known map kept: its cells have no heights,
      :meth:`~mssr_drake.messages.OccupancyGrid.forget_around`) — with ``moved_decay``
      only, whose nodding scanner looks again (a single sweep's table tops would be lost).
    - ``occupancy_grid``: the :class:`OccupancyGrid` so far (abstract).
    - ``point_cloud``: the :class:`PointCloud` so far (abstract).

    It updates at ``period`` (the scanner's), taking in each new frame.
    """

    def __init__(self, *, geometry: RobotGeometry, params: MapParams, grid: OccupancyGrid,
                 period: float, max_range: float, offset: float = 0.0):
        LeafSystem.__init__(self)
        self.geometry, self.params, self.max_range = geometry, params, max_range
        self._scan = self.DeclareAbstractInputPort("scan", Value(LaserScan()))
        self._pose = self.DeclareVectorInputPort("pose", 3)
        self._localization = self.DeclareVectorInputPort(
            "localization_status", len(LocalizationStatus._fields))
        self._planner = self.DeclareAbstractInputPort("planner", Value(object()))
        self._initial = grid.copy().frozen()
        # The map and the cloud are frozen: Drake's copies of the state share them, and
        # the outputs hand them out as they are (copy one to change it).
        self._state = self.DeclareAbstractState(Value(_ProjectorState(
            grid=grid.copy().frozen(), cloud=PointCloud())))
        self.DeclareAbstractOutputPort("occupancy_grid", lambda: Value(grid.copy()),
                                       self._calc_grid,
                                       prerequisites_of_calc={self.all_state_ticket()})
        self.DeclareAbstractOutputPort("point_cloud", lambda: Value(PointCloud()),
                                       self._calc_cloud,
                                       prerequisites_of_calc={self.all_state_ticket()})
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, offset, self._update)

    @property
    def initial_grid(self) -> OccupancyGrid:
        """The map it starts from (frozen): empty, or a known map's static layer."""
        return self._initial

    def _get(self, context) -> _ProjectorState:
        return context.get_abstract_state(int(self._state)).get_value()

    def _calc_grid(self, context, output):
        output.set_value(self._get(context).grid)

    def _calc_cloud(self, context, output):
        output.set_value(self._get(context).cloud)

    def _update(self, context, state):
        old = self._get(context)
        t = context.get_time()
        pose = np.array(self._pose.Eval(context))
        history = np.concatenate((old.history[-2:], ((t, *pose.tolist()),)))
        freeze(history)
        scan = self._scan.Eval(context)
        new = dc.replace(old, history=history)
        wanted = self.params.frames == "all" or scan.sweep_frame
        localization = eval_optional(self._localization, context)
        if localization is not None:
            status = LocalizationStatus(*localization.tolist())
            if int(status.relocalizations) != old.relocalizations:
                new = dc.replace(new, grid=self._initial,
                                 relocalizations=int(status.relocalizations))
            wanted = wanted and int(status.state) == TRACKING
        planner = eval_optional(self._planner, context)
        if planner is not None and planner.clearings > old.clearings \
                and np.all(np.isfinite(pose)):
            new = dc.replace(new, clearings=planner.clearings)
            if new.grid.moved_decay > 0:      # (a scanner that nods: it will look again)
                grid = new.grid.copy()
                grid.forget_around(pose[:2], CLEAR_RADIUS)
                new = dc.replace(new, grid=grid.frozen())
        if scan.frame > old.last_frame and scan.frame >= 0 and wanted:
            if not np.all(np.isfinite(pose)):
                raise SignalError(f"HeightBandProjector: pose is not finite at t = {t}: {pose}")
            poses = interpolate_poses(scan.beam_times, history[:, 0], history[:, 1:])
            grid = new.grid.copy()
            points, band = integrate_frame(grid, scan, poses, self.geometry, self.params,
                                           max_range=self.max_range)
            new = dc.replace(new, grid=grid.frozen(), last_frame=scan.frame,
                             cloud=old.cloud.extended(points, scan.frame, band, scan.reflector))
        elif scan.frame > old.last_frame:
            new = dc.replace(new, last_frame=scan.frame)
        state.get_mutable_abstract_state(int(self._state)).set_value(new)
