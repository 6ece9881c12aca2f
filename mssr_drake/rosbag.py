"""Runs as rosbag2 bags with MCAP storage (docs/rosbag.md): ROS 2 message types on the
standard topics, which ``ros2 bag``, Foxglove and RViz (through ``ros2 bag play``) open.

Written with rosbags (pure Python, Apache-2.0, its ROS 2 Humble message definitions; the
optional extra ``ros``: ``pip install 'mssr-drake[ros]'``). A bag is a folder: ``run/``
holds ``run.mcap`` (which Foxglove and ``ros2 bag`` also open alone) and ``metadata.yaml``.

The frames follow REP 105: ``map`` → ``odom`` → ``base_link`` (``odom`` → ``base_link`` the
wheel odometry's pose, ``map`` → ``odom`` what the estimate corrects it by), ``base_link`` →
``laser`` (the LMS's optical centre, tilted by the mount's pitch at each frame), and
``base_link`` → ``sonar_*`` (static); the truth of a simulation is ``map`` →
``base_link_truth``. The laser's beams (LMS angles, 90° ahead) are a LaserScan's angles less
90°, counter-clockwise about the optical frame's z, stamped at the first beam; a beam without
an echo is +inf, one the LMS reports an error for NaN (REP 117).
"""

import math
from pathlib import Path

import numpy as np

from mssr_drake.errors import MissingExtraError

#: The topics and their ROS 2 types.
TOPICS = {
    "/tf": "tf2_msgs/msg/TFMessage",
    "/tf_static": "tf2_msgs/msg/TFMessage",
    "/scan": "sensor_msgs/msg/LaserScan",
    "/points": "sensor_msgs/msg/PointCloud2",
    "/odom": "nav_msgs/msg/Odometry",
    "/ground_truth": "nav_msgs/msg/Odometry",
    "/map": "nav_msgs/msg/OccupancyGrid",
    "/plan": "nav_msgs/msg/Path",
    "/cmd_vel": "geometry_msgs/msg/Twist",
    "/sonar": "sensor_msgs/msg/Range",
    "/imu/heading": "sensor_msgs/msg/Imu",
}
#: Latched topics (transient local, as map_server's /map and the static transforms).
LATCHED = ("/tf_static", "/map")


def nanoseconds(t: float) -> int:
    """A time [s] as integer nanoseconds (the bag's and the stamps' clock)."""
    return int(round(float(t) * 1e9))


def yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation by ``yaw`` about z."""
    return 0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)


def matrix_quaternion(R) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation matrix (3, 3)."""
    from pydrake.math import RotationMatrix

    q = RotationMatrix(np.asarray(R, float)).ToQuaternion()
    return q.x(), q.y(), q.z(), q.w()


def compose(a, b) -> tuple[float, float, float]:
    """The planar pose a ⊕ b (x, y, θ)."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], a[2] + b[2]


def inverse(a) -> tuple[float, float, float]:
    """The planar pose a⁻¹."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return -c * a[0] - s * a[1], s * a[0] - c * a[1], -a[2]


def ros_occupancy(grid) -> np.ndarray:
    """A map's cells as nav_msgs/OccupancyGrid data (int8, row-major from the origin's
    row): 100 occupied, 0 known free, −1 unknown."""
    data = np.full(grid.shape, -1, np.int8)
    data[grid.known_free()] = 0
    data[grid.occupied()] = 100
    return data.reshape(-1)


def laser_scan_fields(scan, *, range_min: float, range_max: float, scan_time: float) -> dict:
    """A LaserScan frame's fields: its angles less 90°, its first beam's time the stamp's
    (``stamp``), the beams' interval; REP 117's ranges: +inf where the LMS saw no echo (or
    one beyond its maximum), NaN where it reports an error (dazzle, a measurement it could
    not make); ``scan_time`` [s]: the time from one frame to the next."""
    from mssr_drake.lms import ABOVE_MAXIMUM, NO_ECHO, RANGE_MASK

    angles = np.asarray(scan.angles, float) - math.pi / 2
    times = np.asarray(scan.beam_times, float)
    ranges = np.asarray(scan.ranges, float)
    words = np.asarray(scan.words)
    no_echo = ~np.isfinite(ranges)
    if len(words) == len(ranges):
        no_echo &= np.isin(words & RANGE_MASK, (NO_ECHO, ABOVE_MAXIMUM))
    ranges = np.where(np.isfinite(ranges), ranges, np.where(no_echo, np.inf, np.nan))
    step = float(angles[1] - angles[0]) if len(angles) > 1 else 0.0
    dt = float((times[-1] - times[0]) / (len(times) - 1)) if len(times) > 1 else 0.0
    return dict(stamp=float(times[0]) if len(times) else float(scan.time),
                angle_min=float(angles[0]) if len(angles) else 0.0,
                angle_max=float(angles[-1]) if len(angles) else 0.0,
                angle_increment=step, time_increment=dt, scan_time=float(scan_time),
                range_min=float(range_min), range_max=float(range_max),
                ranges=ranges.astype(np.float32),
                intensities=np.asarray(scan.reflector, np.float32)
                if len(scan.reflector) == len(ranges) else np.zeros(0, np.float32))


def require_rosbags() -> None:
    """Refuses, with one line, a bag without rosbags installed (before a run, not after)."""
    try:
        import rosbags.rosbag2  # noqa: F401
    except ImportError:
        raise MissingExtraError("--bag needs rosbags: pip install 'mssr-drake[ros]'") from None


class BagWriter:
    """A rosbag2 bag (MCAP storage) being written: ``write(topic, t, message)`` for the
    :data:`TOPICS`; the message classes are ``types[...]`` (rosbags' ROS 2 Humble ones).
    ``counts``: the messages written per topic."""

    def __init__(self, folder):
        require_rosbags()
        from rosbags.interfaces import (
            Qos,
            QosDurability,
            QosHistory,
            QosLiveliness,
            QosReliability,
            QosTime,
        )
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore

        self.folder = Path(folder)
        self.types = get_typestore(Stores.ROS2_HUMBLE)
        never = QosTime(sec=0, nsec=0)

        def qos(durability):
            return Qos(history=QosHistory.KEEP_LAST, depth=1 if durability else 10,
                       reliability=QosReliability.RELIABLE,
                       durability=QosDurability.TRANSIENT_LOCAL if durability
                       else QosDurability.VOLATILE, deadline=never, lifespan=never,
                       liveliness=QosLiveliness.AUTOMATIC, liveliness_lease_duration=never,
                       avoid_ros_namespace_conventions=False)

        self._qos = qos
        self._writer = Writer(self.folder, version=9, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self._connections = {}
        self.counts = {}

    def message(self, typename: str, **fields):
        return self.types.types[typename](**fields)

    def header(self, t: float, frame_id: str):
        ns = nanoseconds(t)
        stamp = self.message("builtin_interfaces/msg/Time", sec=ns // 1_000_000_000,
                             nanosec=ns % 1_000_000_000)
        return self.message("std_msgs/msg/Header", stamp=stamp, frame_id=frame_id)

    def pose(self, x: float, y: float, z: float, q):
        return self.message(
            "geometry_msgs/msg/Pose",
            position=self.message("geometry_msgs/msg/Point", x=float(x), y=float(y), z=float(z)),
            orientation=self.message("geometry_msgs/msg/Quaternion", x=q[0], y=q[1], z=q[2],
                                     w=q[3]))

    def transform(self, t: float, parent: str, child: str, xyz, q):
        return self.message(
            "geometry_msgs/msg/TransformStamped", header=self.header(t, parent),
            child_frame_id=child, transform=self.message(
                "geometry_msgs/msg/Transform",
                translation=self.message("geometry_msgs/msg/Vector3", x=float(xyz[0]),
                                         y=float(xyz[1]), z=float(xyz[2])),
                rotation=self.message("geometry_msgs/msg/Quaternion", x=q[0], y=q[1], z=q[2],
                                      w=q[3])))

    def vector3(self, x=0.0, y=0.0, z=0.0):
        return self.message("geometry_msgs/msg/Vector3", x=float(x), y=float(y), z=float(z))

    def write(self, topic: str, t: float, message) -> None:
        typename = TOPICS[topic]
        connection = self._connections.get(topic)
        if connection is None:
            connection = self._connections[topic] = self._writer.add_connection(
                topic, typename, typestore=self.types,
                offered_qos_profiles=[self._qos(topic in LATCHED)])
        # (the log time is unsigned: the first LMS frame's first beams are timed before the
        # simulation's 0, as the stamp of its header says — a negative ROS time is legal)
        self._writer.write(connection, max(nanoseconds(t), 0),
                           self.types.serialize_cdr(message, typename))
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def close(self) -> None:
        self._writer.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
