"""Offline 3D replays: a Meshcat scene saved as one self-contained HTML file.

The world's primitives (read from the SceneGraph, as everything else), the
robot, and the sweep's frames as point clouds that appear one after the
other as the animation plays. ``Meshcat.StaticHtml()`` inlines the viewer, so
the file opens in a browser with no server and no network.
"""

from pathlib import Path

import numpy as np

from mssr_drake.raycast import BOX, CYLINDER, SPHERE
from mssr_drake.results import write_bytes_atomic
from mssr_drake.world import World, primitive_shape

# See-through, so that the points inside the world stay visible.
_COLORS = {BOX: (0.75, 0.75, 0.72, 0.35), CYLINDER: (0.7, 0.7, 0.75, 0.5),
           SPHERE: (0.8, 0.5, 0.7, 0.5)}


def _meshcat():
    from pydrake.geometry import Meshcat, MeshcatParams

    from mssr_drake.world import quiet_drake

    # Localhost only (StartMeshcat() would listen on every interface); the
    # server is only the means to StaticHtml, so its address is not logged.
    with quiet_drake():
        return Meshcat(MeshcatParams(host="localhost"))


def draw_world(meshcat, world: World, *, prefix="world", skip_below=-0.01):
    """Adds the world's bounded primitives (not the floor's half-space) to ``meshcat``."""
    from pydrake.geometry import Rgba
    from pydrake.math import RigidTransform, RotationMatrix

    prims = world.primitives
    for b in range(len(prims)):
        kind = prims.kind[b]
        if kind not in _COLORS:
            continue
        h = prims.half[b]
        shape = primitive_shape(kind, h)
        rgba = (0.9, 0.85, 0.2, 1.0) if world.reflective[b] else _COLORS[kind]
        if prims.p_WG[b, 2] + h[2] < skip_below:  # the floor slab: drawn thin and dark
            rgba = (0.35, 0.3, 0.25, 1.0)
        path = f"{prefix}/{b:03d}_{world.names[b].replace('::', '_')}"
        meshcat.SetObject(path, shape, Rgba(*rgba))
        meshcat.SetTransform(path, RigidTransform(RotationMatrix(prims.R_WG[b]), prims.p_WG[b]))


def draw_robot(meshcat, pose, *, height=1.1, path="robot"):
    from pydrake.geometry import Box, Rgba
    from pydrake.math import RigidTransform, RotationMatrix

    meshcat.SetObject(path, Box(0.5, 0.4, height), Rgba(0.25, 0.3, 0.45, 0.6))
    meshcat.SetTransform(path, RigidTransform(RotationMatrix.MakeZRotation(pose[2]),
                                              [pose[0], pose[1], height / 2]))


def _height_colors(z, lo=0.0, hi=2.0):
    import matplotlib

    u = np.clip((np.asarray(z) - lo) / (hi - lo), 0, 1)
    return matplotlib.colormaps["viridis"](u)[:, :3]


def sweep_replay_html(world: World, cloud, pose, path: str | Path, *, frame_times=None,
                      band=(0.8, 1.2), frames_per_second=10.0) -> Path:
    """Writes an offline HTML replay of a sweep: frame k's points appear at its time."""
    from pydrake.geometry import MeshcatAnimation, Rgba
    from pydrake.perception import BaseField, Fields, PointCloud

    meshcat = _meshcat()
    draw_world(meshcat, world)
    draw_robot(meshcat, pose)
    frames = np.unique(cloud.frame)
    animation = MeshcatAnimation(frames_per_second)
    for i, k in enumerate(frames):
        m = cloud.frame == k
        pc = PointCloud(int(m.sum()), Fields(BaseField.kXYZs | BaseField.kRGBs))
        pc.mutable_xyzs()[:] = cloud.points_W[m].T
        rgb = _height_colors(cloud.points_W[m, 2])
        rgb[cloud.in_band[m]] = (1.0, 0.1, 0.1)  # in the height band: red
        pc.mutable_rgbs()[:] = (255 * rgb.T).astype(np.uint8)
        name = f"sweep/frame_{int(k):03d}"
        meshcat.SetObject(name, pc, 0.03, Rgba(1, 1, 1, 1))
        animation.SetProperty(0, name, "visible", False)
        animation.SetProperty(i + 1, name, "visible", True)
    meshcat.SetAnimation(animation)
    # Look over the robot's shoulder, down the direction it scans.
    ahead = np.array([np.cos(pose[2]), np.sin(pose[2]), 0.0])
    base = np.array([pose[0], pose[1], 0.0])
    meshcat.SetCameraPose(base - 4.0 * ahead + [0, 0, 4.5], base + 3.0 * ahead + [0, 0, 0.5])
    html = meshcat.StaticHtml()
    return write_bytes_atomic(path, html.encode())


def drive_replay_html(world: World, t, poses, path: str | Path, *, planned_xy=None,
                      height: float = 1.1, frames_per_second: float = 10.0,
                      people=None) -> Path:
    """Writes an offline HTML replay of a drive: the robot moves along ``poses`` (N, 3) at
    times ``t``, over the world, with the planned path (k, 2) drawn on the floor; and
    ``people`` (xy (N, k, 2), radius, height), if any walked there, moving too."""
    from pydrake.geometry import Cylinder, MeshcatAnimation, Rgba
    from pydrake.math import RigidTransform, RotationMatrix

    meshcat = _meshcat()
    draw_world(meshcat, world)
    draw_robot(meshcat, poses[0], height=height)
    walkers = None if people is None else np.asarray(people[0], float)
    if walkers is not None:
        for j in range(walkers.shape[1]):
            meshcat.SetObject(f"people/{j}", Cylinder(people[1], people[2]),
                              Rgba(0.85, 0.55, 0.2, 0.9))
    if planned_xy is not None and len(planned_xy) > 1:
        line = np.vstack([np.asarray(planned_xy, float).T, np.full(len(planned_xy), 0.02)])
        meshcat.SetLine("plan", line, 3.0, Rgba(0.1, 0.6, 0.1, 1.0))
    trail = np.vstack([np.asarray(poses, float)[:, :2].T, np.full(len(poses), 0.03)])
    meshcat.SetLine("driven", trail, 2.0, Rgba(0.2, 0.2, 0.9, 1.0))
    animation = MeshcatAnimation(frames_per_second)
    t = np.asarray(t, float)
    frame_times = np.arange(0.0, t[-1] + 1e-9, 1.0 / frames_per_second)
    for k, tk in enumerate(frame_times):
        i = min(int(np.searchsorted(t, tk)), len(t) - 1)
        x, y, th = poses[i]
        animation.SetTransform(k, "robot", RigidTransform(RotationMatrix.MakeZRotation(th),
                                                          [x, y, height / 2]))
        if walkers is not None:
            for j, (px, py) in enumerate(walkers[i]):
                animation.SetTransform(k, f"people/{j}",
                                       RigidTransform([px, py, people[2] / 2]))
    meshcat.SetAnimation(animation)
    lo, hi = world.xy_bounds()
    centre = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, 0.0])
    span = float(max(hi[0] - lo[0], hi[1] - lo[1]))
    meshcat.SetCameraPose(centre + [0.0, -0.9 * span, 0.9 * span], centre)
    html = meshcat.StaticHtml()
    return write_bytes_atomic(path, html.encode())
