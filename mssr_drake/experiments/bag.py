"""A run as a rosbag2 bag (``--bag`` on ``mssr navigate``, ``map``, ``experiment fig13``,
``hw run`` and ``hw replay``; docs/rosbag.md): the loggers a run needs for it, and the bag
written from their records and the run's logs (:mod:`mssr_drake.rosbag`)."""

import math

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from mssr_drake.diagram import AddClosedLoop, ClosedLoop
from mssr_drake.kinematics import odometry_arc, wheel_speeds_to_twist
from mssr_drake.lms import frame_period
from mssr_drake.rosbag import (
    BagWriter,
    compose,
    inverse,
    laser_scan_fields,
    matrix_quaternion,
    ros_occupancy,
    yaw_quaternion,
)
from mssr_drake.world import load_robot_geometry

#: The vector logs a bag needs beyond the run's own.
BAG_LOGS = ("sonar.ranges", "sonar.times", "base.wheel_speed_measured")
#: The map goes into the bag this often [s] while it changes (and at the end).
MAP_PERIOD = 5.0


class ValueLogger(LeafSystem):
    """Keeps ``(time, keep(value))`` of an abstract input at each ``period`` where
    ``key(value)`` changed (each new LMS frame, each new plan); an analysis's logger, as
    Drake's ``VectorLogSink`` is one for vectors."""

    def __init__(self, model, *, period: float, key=None, keep=None):
        LeafSystem.__init__(self)
        self.records: list = []
        self._key, self._keep, self._last = key, keep, object()
        self._input = self.DeclareAbstractInputPort("value", Value(model))
        self.DeclarePeriodicPublishEvent(period, 0.0, self._publish)

    def _publish(self, context):
        value = self._input.Eval(context)
        key = self._key(value) if self._key is not None else None
        if key is None and self._key is not None:
            return
        if self._key is None or key != self._last:
            self._last = key
            self.records.append((context.get_time(),
                                 self._keep(value) if self._keep else value))


def add_bag_loggers(builder, station, navigation, scenario) -> dict:
    """The ValueLoggers of a bag: each LMS frame, the compass's readings, the map every
    MAP_PERIOD, each new plan; by name."""
    from mssr_drake.messages import LaserScan, Measurement

    loggers = {}

    def add(name, system, port, model, **kw):
        if system.HasOutputPort(port):
            logger = builder.AddNamedSystem(f"bag_{name}", ValueLogger(model, **kw))
            builder.Connect(system.GetOutputPort(port), logger.get_input_port())
            loggers[name] = logger

    frames = frame_period(scenario.scanner)
    add("scans", station, "scanner.scan", LaserScan(), period=frames / 2,
        key=lambda scan: scan.frame if scan.frame >= 0 else None)
    add("compass", station, "compass.heading", Measurement(),
        period=0.5 / scenario.sensors.compass.rate_hz,
        key=lambda m: m.seq if m.seq >= 0 else None)
    add("maps", navigation, "navigation_map", object(), period=MAP_PERIOD,
        key=lambda grid: grid.occupied_count())
    add("plans", navigation, "plan", object(), period=0.1,
        key=lambda state: ((state.replans, len(state.plan.points)) if len(state.plan.points)
                           else None),           # (none before the first plan)
        keep=lambda state: np.array(state.plan.points, float))
    return loggers


def MakeBaggedLoop(scenario, *, extra_logs=(), **kwargs) -> tuple[ClosedLoop, dict]:
    """The closed loop of :func:`~mssr_drake.diagram.MakeClosedLoop` (``kwargs`` are its) with
    the logs and loggers a bag needs; returns (the loop, the bag's loggers by name)."""
    builder = DiagramBuilder()
    station, navigation, loggers = AddClosedLoop(
        builder, scenario, extra_logs=tuple(extra_logs) + BAG_LOGS, **kwargs)
    bag_loggers = add_bag_loggers(builder, station, navigation, scenario)
    diagram = builder.Build()
    diagram.set_name("mssr_closed_loop")
    return ClosedLoop(diagram=diagram, station=station, navigation=navigation, loggers=loggers,
                      hardware=kwargs.get("hardware", False)), bag_loggers


def bag_record(loop: ClosedLoop, context, bag_loggers: dict) -> dict:
    """What :func:`write_bag` needs of a loop of :func:`MakeBaggedLoop` that has run to
    ``context``: the logs' times ``t`` and ``series``, the ``truth`` (None on the hardware
    station), the loggers' records (``bag``), the map and the point cloud at the end. (The logs
    as they are: the bag's samples are log.csv's.)"""
    series = {name: logger.FindLog(context).data().T.copy()
              for name, logger in loop.loggers.items()}
    t = loop.loggers["twist_command"].FindLog(context).sample_times().copy()
    nav_context = loop.navigation.GetMyContextFromRoot(context)

    def output(name):
        return (loop.navigation.GetOutputPort(name).Eval(nav_context)
                if loop.navigation.HasOutputPort(name) else None)

    return {"t": t, "series": series, "truth": series.get("ground_truth.pose"),
            "bag": {name: logger.records for name, logger in bag_loggers.items()},
            "grid": output("navigation_map"), "point_cloud": output("point_cloud")}


#: A result folder's bag: ``<out>/run/`` (``metadata.yaml`` and ``run.mcap``).
BAG_FOLDER = "run"


def write_bag_folder(run: dict, out, scenario) -> dict:
    """The run's bag in ``out``/run/ (:func:`write_bag`); the summary's ``bag`` entry: the
    folder and the messages written per topic."""
    from pathlib import Path

    return {"folder": BAG_FOLDER, "messages": write_bag(run, Path(out) / BAG_FOLDER, scenario)}


def write_bag(run: dict, folder, scenario) -> dict:
    """The run as a bag in ``folder`` (a rosbag2 folder: ``<folder>/<name>.mcap`` and
    ``metadata.yaml``); returns the messages written per topic. ``run``: the logs ``t``,
    ``series`` and ``truth`` (or None: no /ground_truth), the loggers' records ``bag``, the
    final ``grid`` and ``point_cloud`` (:func:`bag_record`, or a navigation run's)."""
    records = run["bag"]
    t, truth, series = run["t"], run["truth"], run["series"]
    geometry = load_robot_geometry()
    estimate = series.get("pose_estimate", series.get("base.pose_measured", truth))
    # the wheel odometry from the start (REP 105's odom frame: where the robot started)
    wheels = series["base.wheel_speed_measured"]
    odom = wheel_odometry(t, wheels, scenario.robot)
    with BagWriter(folder) as bag:
        static = [bag.transform(0.0, "base_link", name, position, yaw_quaternion(yaw))
                  for name, (position, yaw) in geometry.sonars.items()]
        bag.write("/tf_static", 0.0, bag.message("tf2_msgs/msg/TFMessage", transforms=static))
        twist = series["twist_command"]
        for k in range(len(t)):
            tk = float(t[k])
            odom_k = tuple(odom[k].tolist())
            map_to_odom = compose(tuple(estimate[k].tolist()), inverse(odom_k))
            transforms = [
                bag.transform(tk, "map", "odom", (*map_to_odom[:2], 0.0),
                              yaw_quaternion(map_to_odom[2])),
                bag.transform(tk, "odom", "base_link", (*odom_k[:2], 0.0),
                              yaw_quaternion(odom_k[2]))]
            if truth is not None:
                transforms.append(bag.transform(tk, "map", "base_link_truth",
                                                (*truth[k, :2], 0.0),
                                                yaw_quaternion(float(truth[k, 2]))))
            bag.write("/tf", tk, bag.message("tf2_msgs/msg/TFMessage", transforms=transforms))
            v, w = (float(x) for x in twist[k])
            velocity = bag.message("geometry_msgs/msg/Twist", linear=bag.vector3(v),
                                   angular=bag.vector3(z=w))
            bag.write("/cmd_vel", tk, velocity)
            bag.write("/odom", tk, _odometry(bag, tk, "odom", "base_link", odom_k,
                                             _wheel_twist(bag, wheels[k], scenario.robot)))
            if truth is not None:
                bag.write("/ground_truth", tk, _odometry(bag, tk, "map", "base_link_truth",
                                                         tuple(truth[k].tolist()), None))
        _write_scans(bag, records.get("scans", []), geometry, scenario)
        _write_sonar(bag, t, series, geometry, scenario)
        for tk, m in records.get("compass", []):
            _write_heading(bag, float(m.time), m, scenario)
        final = [(float(t[-1]), run["grid"])] if run["grid"] is not None and len(t) else []
        for tk, grid in records.get("maps", []) + final:
            _write_map(bag, float(tk), grid)
        for tk, points in records.get("plans", []):
            poses = [bag.message("geometry_msgs/msg/PoseStamped", header=bag.header(tk, "map"),
                                 pose=bag.pose(x, y, 0.0, yaw_quaternion(0.0)))
                     for x, y in points.tolist()]
            bag.write("/plan", tk, bag.message("nav_msgs/msg/Path",
                                               header=bag.header(tk, "map"), poses=poses))
        cloud = run.get("point_cloud")
        if cloud is not None and len(cloud.points_W):   # (a fixed scanner's run has none)
            sweep_end = max((float(s.time) for _, s in records.get("scans", []) if s.sweep_frame),
                            default=float(t[0]))
            _write_cloud(bag, sweep_end, np.asarray(cloud.points_W, np.float32))
        return dict(bag.counts)


def _odometry(bag, t, frame, child, pose, twist):
    covariance = np.zeros(36)
    return bag.message(
        "nav_msgs/msg/Odometry", header=bag.header(t, frame), child_frame_id=child,
        pose=bag.message("geometry_msgs/msg/PoseWithCovariance",
                         pose=bag.pose(pose[0], pose[1], 0.0, yaw_quaternion(pose[2])),
                         covariance=covariance),
        twist=bag.message("geometry_msgs/msg/TwistWithCovariance",
                          twist=twist or bag.message("geometry_msgs/msg/Twist",
                                                     linear=bag.vector3(),
                                                     angular=bag.vector3()),
                          covariance=covariance))


def wheel_odometry(t, wheels, robot) -> np.ndarray:
    """The pose (T, 3) dead-reckoned from the measured wheel speeds (T, 2) from (0, 0, 0)
    at the first time, on the nominal wheels (eq. 2; the speeds held over each interval)."""
    poses = np.zeros((len(t), 3))
    pose = (0.0, 0.0, 0.0)
    for k in range(1, len(t)):
        pose, _ = odometry_arc(pose, float(wheels[k - 1, 0]), float(wheels[k - 1, 1]),
                               float(t[k] - t[k - 1]), robot.wheel_radius, robot.wheel_radius,
                               robot.wheel_base)
        poses[k] = pose
    return poses


def _wheel_twist(bag, wheels, robot):
    v, w = wheel_speeds_to_twist(float(wheels[0]), float(wheels[1]),
                                 wheel_radius=robot.wheel_radius, wheel_base=robot.wheel_base)
    return bag.message("geometry_msgs/msg/Twist", linear=bag.vector3(v),
                       angular=bag.vector3(z=w))


def _write_scans(bag, scans, geometry, scenario) -> None:
    period = frame_period(scenario.scanner)
    for _, scan in scans:
        fields = laser_scan_fields(scan, range_min=0.0, range_max=scenario.scanner.max_range,
                                   scan_time=period)
        t = fields.pop("stamp")
        pitch = float(np.mean(scan.pitch)) if len(scan.pitch) else 0.0
        R, p = geometry.laser_pose_in_base([pitch])
        bag.write("/tf", t, bag.message("tf2_msgs/msg/TFMessage", transforms=[
            bag.transform(t, "base_link", "laser", p[0], matrix_quaternion(R[0]))]))
        bag.write("/scan", t, bag.message("sensor_msgs/msg/LaserScan",
                                          header=bag.header(t, "laser"), **fields))


def _write_sonar(bag, t, series, geometry, scenario) -> None:
    if "sonar.ranges" not in series:
        return
    names = list(geometry.sonars)
    p = scenario.sensors.sonar
    ranges, times = series["sonar.ranges"], series["sonar.times"]
    last = np.full(len(names), np.nan)
    for k in range(len(t)):
        for j, name in enumerate(names):
            tj = times[k, j]
            if not math.isfinite(tj) or tj == last[j]:
                continue
            last[j] = tj
            r = float(ranges[k, j])
            bag.write("/sonar", float(tj), bag.message(
                "sensor_msgs/msg/Range", header=bag.header(float(tj), name), radiation_type=0,
                field_of_view=float(2 * math.radians(p.cone_half_angle_deg)),
                min_range=float(p.min_range), max_range=float(p.max_range),
                range=r if math.isfinite(r) else math.inf))


def _write_heading(bag, t, m, scenario) -> None:
    """The compass's heading as an Imu's orientation: yaw measured (its noise's variance),
    roll and pitch not (a variance no one trusts), no rates or accelerations (REP 145:
    their covariances' first element −1)."""
    heading = float(np.asarray(m.values, float).reshape(-1)[0])
    std = math.radians(scenario.sensors.compass.noise_std_deg)
    orientation_covariance = np.diag([1e6, 1e6, std * std]).reshape(-1)
    unknown = np.zeros(9)
    unknown[0] = -1.0
    x, y, z, w = yaw_quaternion(heading)
    bag.write("/imu/heading", t, bag.message(
        "sensor_msgs/msg/Imu", header=bag.header(t, "base_link"),
        orientation=bag.message("geometry_msgs/msg/Quaternion", x=x, y=y, z=z, w=w),
        orientation_covariance=orientation_covariance,
        angular_velocity=bag.vector3(), angular_velocity_covariance=unknown,
        linear_acceleration=bag.vector3(), linear_acceleration_covariance=unknown.copy()))


def _write_map(bag, t, grid) -> None:
    ny, nx = grid.shape
    info = bag.message(
        "nav_msgs/msg/MapMetaData", map_load_time=bag.header(t, "").stamp,
        resolution=float(grid.resolution), width=int(nx), height=int(ny),
        origin=bag.pose(grid.origin[0], grid.origin[1], 0.0, yaw_quaternion(0.0)))
    bag.write("/map", t, bag.message("nav_msgs/msg/OccupancyGrid", header=bag.header(t, "map"),
                                     info=info, data=ros_occupancy(grid)))


def _write_cloud(bag, t, points) -> None:
    fields = [bag.message("sensor_msgs/msg/PointField", name=name, offset=4 * i, datatype=7,
                          count=1) for i, name in enumerate("xyz")]       # 7: FLOAT32
    data = np.ascontiguousarray(points, np.float32).view(np.uint8).reshape(-1)
    bag.write("/points", t, bag.message(
        "sensor_msgs/msg/PointCloud2", header=bag.header(t, "map"), height=1,
        width=int(len(points)), fields=fields, is_bigendian=False, point_step=12,
        row_step=12 * int(len(points)), data=data, is_dense=True))
