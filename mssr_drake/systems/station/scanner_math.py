"""The simulated LMS's math: its beams cast against the world (no Drake system).

Each beam is cast from the mount pose (the robot's SDF) at its own pitch and the
robot's pose at its own time; what the device makes of the ranges (the mm words,
the error codes, the reflector bits) is the data sheet's, :mod:`mssr_drake.lms`.
"""

import numpy as np

from mssr_drake.raycast import cast_fans, cast_rays
from mssr_drake.world import RobotGeometry, World


def base_transforms(poses):
    """(R_WB (N,3,3), p_WB (N,3)) of planar base poses (N, 3) = (x, y, θ)."""
    poses = np.atleast_2d(np.asarray(poses, float))
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    R = np.zeros((poses.shape[0], 3, 3))
    R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1], R[:, 2, 2] = c, -s, s, c, 1.0
    p = np.column_stack([poses[:, 0], poses[:, 1], np.zeros(poses.shape[0])])
    return R, p


# Up to this many (beam, primitive) pairs, casting every pair beats the fans' broad phase.
_DENSE_PAIRS = 8192


def cast_frames(world: World, base_poses, pitch, angles, geometry: RobotGeometry, max_range):
    """True ranges and hit indices (F, A) of frames of beams, each beam at its own pose and pitch.

    ``base_poses`` (F, A, 3) and ``pitch`` (F, A) are per beam; the middle
    beam of each frame fixes the nominal fan that steers the broad phase.
    Also returns the beams' world origins and directions as (x, y, z)
    component tuples of (F, A) arrays.
    """
    F, A = pitch.shape
    base_poses = np.broadcast_to(base_poses, (F, A, 3))
    origins, directions = geometry.laser_rays_W(base_poses, pitch, angles[None, :])
    if F * A * len(world.primitives) <= _DENSE_PAIRS:
        # Few (beam, primitive) pairs (one frame in a small world): every pair, densely.
        ranges, hit = cast_rays(world.primitives, np.stack([c.ravel() for c in origins], 1),
                                np.stack([c.ravel() for c in directions], 1),
                                max_range=2 * max_range)
        return ranges.reshape(F, A), hit.reshape(F, A), origins, directions
    mid = A // 2
    R_WB, _ = base_transforms(base_poses[:, mid])
    R_BL, _ = geometry.laser_pose_in_base(pitch[:, mid])
    R_WL = R_WB @ R_BL
    axis_x = -R_WL[:, :, 1]   # 0°: the scanner's right
    axis_y = R_WL[:, :, 0]    # 90°: ahead
    o_mid = np.column_stack([o[:, mid] for o in origins])
    ranges, hit = cast_fans(world.primitives, o_mid, axis_x, axis_y, angles,
                            max_range=2 * max_range, beam_origins=origins,
                            beam_directions=directions)
    return ranges, hit, origins, directions
