"""A live view in Meshcat: the robot, the 3D points as they arrive, the height-band map,
the plan and the driven path, in a browser while a run goes on (``--meshcat``).

:func:`live_meshcat` opens a Meshcat server bound to 127.0.0.1 only (Drake's
``StartMeshcat()`` would listen on every interface) and, for the block it guards, has
:func:`mssr_drake.diagram.AddClosedLoop` add a :class:`LiveView` to every closed loop it
builds, and :func:`mssr_drake.diagram.make_simulator` pace the simulation at real time, so
that what the browser shows is watchable. Outside such a block nothing changes.
"""

import contextlib
import contextvars

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from mssr_drake.messages import OccupancyGrid, PlannerState, PointCloud

_MESHCAT = contextvars.ContextVar("mssr_live_meshcat", default=None)

#: How often the view is redrawn [s of the diagram's time]; the points, the map and the
#: plan only when they changed.
PUBLISH_PERIOD = 0.1


def live_meshcat_instance():
    """The Meshcat of the enclosing :func:`live_meshcat` block, or None."""
    return _MESHCAT.get()


@contextlib.contextmanager
def live_meshcat(port: int | None = None):
    """A Meshcat server on 127.0.0.1 (``port``: default the first free from 7000) for the
    runs inside the block. Yields the Meshcat; ``web_url()`` is its address."""
    from pydrake.geometry import Meshcat, MeshcatParams

    from mssr_drake.world import quiet_drake

    params = MeshcatParams(host="127.0.0.1")
    if port is not None:
        params.port = port
    with quiet_drake():                       # its own log line; the command prints the URL
        meshcat = Meshcat(params)
    token = _MESHCAT.set(meshcat)
    try:
        yield meshcat
    finally:
        _MESHCAT.reset(token)


class LiveView(LeafSystem):
    """Draws a closed loop in Meshcat as it runs.

    .. pydrake_system::

        name: LiveView
        input_ports:
        - pose
        - pose_estimate (optional)
        - point_cloud (optional)
        - navigation_map (optional)
        - plan (optional)
        - people (optional)

    ``pose`` is what the robot is drawn at (the true pose in simulation, the estimate on
    the robot); a connected ``pose_estimate`` is drawn as a second path. The world's
    primitives are drawn once, at the start. A periodic publish (every ``period``) moves
    the robot, extends the paths, and redraws the points (coloured by height, those in
    the height band red), the map's occupied cells and the plan when a new message came.
    With ``people`` ((how many, radius, height) of those walking in the simulated world),
    its ``people`` port takes their (x, y, vx, vy) and each is drawn as its cylinder.
    """

    def __init__(self, meshcat, *, world=None, period: float = PUBLISH_PERIOD,
                 max_points: int = 200_000, people=None):
        super().__init__()
        self.meshcat, self.world, self.max_points = meshcat, world, max_points
        self.people = people
        self._people = (self.DeclareVectorInputPort("people", 4 * people[0])
                        if people is not None else None)
        self._pose = self.DeclareVectorInputPort("pose", 3)
        self._estimate = self.DeclareVectorInputPort("pose_estimate", 3)
        self._cloud = self.DeclareAbstractInputPort("point_cloud", AbstractValue.Make(PointCloud()))
        self._map = self.DeclareAbstractInputPort("navigation_map",
                                                  AbstractValue.Make(OccupancyGrid.empty(
                                                      np.zeros(2), 1.0, 1.0, 1.0)))
        self._plan = self.DeclareAbstractInputPort("plan", AbstractValue.Make(PlannerState()))
        self.DeclareInitializationPublishEvent(self._start)
        self.DeclarePeriodicPublishEvent(period, 0.0, self._draw)
        self._path, self._estimates = [], []
        self._last = {}                        # port name -> the message drawn last

    def get_pose_input_port(self):
        return self._pose

    def _start(self, context):
        from mssr_drake.viz import draw_world

        self.meshcat.Delete("/mssr")
        if self.world is not None:
            draw_world(self.meshcat, self.world, prefix="/mssr/world")
            # Looking down on the whole world from above its near side.
            lo, hi = self.world.xy_bounds(0.0)
            centre, span = (lo + hi) / 2, float(np.max(hi - lo))
            self.meshcat.SetCameraPose([centre[0], lo[1] - 0.1 * span, 0.55 * span],
                                       [centre[0], centre[1], 0.0])
        if self.people is not None:
            from pydrake.geometry import Cylinder, Rgba

            for j in range(self.people[0]):
                self.meshcat.SetObject(f"/mssr/people/{j}",
                                       Cylinder(self.people[1], self.people[2]),
                                       Rgba(0.85, 0.55, 0.2, 0.9))
        self._path, self._estimates, self._last = [], [], {}
        self._draw(context)

    def _changed(self, port, context):
        """The port's message if it is connected and not the one drawn last (the messages
        are immutable: a new one is a new object), else None."""
        if not port.HasValue(context):
            return None
        value = port.Eval(context)
        if self._last.get(port.get_name()) is value:
            return None
        self._last[port.get_name()] = value
        return value

    def _draw(self, context):
        from mssr_drake.viz import draw_robot

        pose = self._pose.Eval(context)
        if np.all(np.isfinite(pose)):
            draw_robot(self.meshcat, pose, path="/mssr/robot")
            self._path.append(pose[:2].copy())
            self._line("/mssr/driven_path", self._path, (0.1, 0.2, 0.9, 1.0), 0.02)
        if self._estimate.HasValue(context):
            estimate = self._estimate.Eval(context)
            if np.all(np.isfinite(estimate)):
                self._estimates.append(estimate[:2].copy())
                self._line("/mssr/estimated_path", self._estimates, (0.0, 0.8, 0.8, 1.0), 0.03)
        cloud = self._changed(self._cloud, context)
        if cloud is not None and len(cloud.points_W):
            self._points(cloud)
        grid = self._changed(self._map, context)
        if grid is not None:
            self._grid(grid)
        plan = self._changed(self._plan, context)
        if plan is not None and len(plan.plan.points):
            self._line("/mssr/plan", plan.plan.points, (1.0, 0.6, 0.0, 1.0), 0.06)
        if self._people is not None and self._people.HasValue(context):
            from pydrake.math import RigidTransform

            states = np.asarray(self._people.Eval(context)).reshape(-1, 4)
            for j, (x, y, _, _) in enumerate(states):
                self.meshcat.SetTransform(f"/mssr/people/{j}",
                                          RigidTransform([x, y, self.people[2] / 2]))

    def _line(self, path, xy, rgba, z):
        from pydrake.geometry import Rgba

        xy = np.asarray(xy, float).reshape(-1, 2)
        if len(xy) < 2:
            return
        vertices = np.vstack([xy.T, np.full(len(xy), z)])
        self.meshcat.SetLine(path, vertices, 3.0, Rgba(*rgba))

    def _set_cloud(self, path, xyz, size, rgba=(1, 1, 1, 1), colors=None):
        """Points (3, N) at ``path``, one colour (``rgba``) or one each (``colors``, (3, N)
        in [0, 1])."""
        from pydrake.geometry import Rgba
        from pydrake.perception import BaseField, Fields
        from pydrake.perception import PointCloud as DrakeCloud

        fields = BaseField.kXYZs | (BaseField.kRGBs if colors is not None else 0)
        cloud = DrakeCloud(xyz.shape[1], Fields(fields))
        cloud.mutable_xyzs()[:] = xyz
        if colors is not None:
            cloud.mutable_rgbs()[:] = (255 * colors).astype(np.uint8)
        self.meshcat.SetObject(path, cloud, size, Rgba(*rgba))

    def _points(self, cloud):
        points = cloud.points_W[-self.max_points:]
        z = np.clip(points[:, 2] / 2.0, 0.0, 1.0)            # by height, 0 to 2 m
        colors = np.vstack([0.2 + 0.6 * z, 0.3 + 0.4 * z, 0.9 - 0.6 * z])
        colors[:, cloud.in_band[-self.max_points:]] = [[0.9], [0.1], [0.1]]   # in the band: red
        self._set_cloud("/mssr/points", points.T, 0.03, colors=colors)

    def _grid(self, grid: OccupancyGrid):
        tri = grid.trinary()
        for name, value, rgba in (("occupied", 1, (0.05, 0.05, 0.05, 1.0)),
                                  ("free", 0, (0.6, 0.9, 0.6, 1.0))):
            rows, cols = np.nonzero(tri == value)
            path = f"/mssr/map/{name}"
            if len(rows) == 0:
                self.meshcat.Delete(path)
                continue
            xyz = np.vstack([grid.origin[0] + (cols + 0.5) * grid.resolution,
                             grid.origin[1] + (rows + 0.5) * grid.resolution,
                             np.full(len(rows), 0.005 if value == 1 else 0.0)])
            self._set_cloud(path, xyz, grid.resolution, rgba)


def AddLiveView(builder, meshcat, *, station, navigation, world=None,
                people=None) -> LiveView:
    """Adds a :class:`LiveView` to ``builder`` and connects what the loop has: the true pose
    (simulation) or the estimate (hardware) as the robot's, the estimate, the point cloud,
    the map and the plan, and the people walking in a simulated world (``people``: the
    scenario's :class:`~mssr_drake.scenario.PeopleParams`)."""
    walking = None
    if people is not None and station.HasOutputPort("people.state"):
        walking = (station.GetOutputPort("people.state").size() // 4, people.radius,
                   people.height)
    view = builder.AddNamedSystem("live_view", LiveView(meshcat, world=world, people=walking))
    estimate = (navigation.GetOutputPort("pose_estimate")
                if navigation.HasOutputPort("pose_estimate") else None)
    if station.HasOutputPort("ground_truth.pose"):            # simulated: the truth, and
        builder.Connect(station.GetOutputPort("ground_truth.pose"), view.get_pose_input_port())
        if estimate is not None:                              # the estimate beside it
            builder.Connect(estimate, view.GetInputPort("pose_estimate"))
    else:                                                     # the robot: what it knows
        builder.Connect(estimate if estimate is not None
                        else station.GetOutputPort("base.pose_measured"),
                        view.get_pose_input_port())
    for port in ("point_cloud", "navigation_map", "plan"):
        if navigation.HasOutputPort(port):
            builder.Connect(navigation.GetOutputPort(port), view.GetInputPort(port))
    if walking is not None:
        builder.Connect(station.GetOutputPort("people.state"), view.GetInputPort("people"))
    return view
