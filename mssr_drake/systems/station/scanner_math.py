"""The simulated LMS's math: its beams cast against the world (no Drake system).

Each beam is cast from the mount pose (the robot's SDF) at its own pitch and the
robot's pose at its own time; what the device makes of the ranges (the mm words,
the error codes, the reflector bits) is the data sheet's, :mod:`mssr_drake.lms`.
"""

import numpy as np

from mssr_drake.world import RobotGeometry, World


def cast_frames(world: World, base_poses, pitch, angles, geometry: RobotGeometry, max_range):
    """True ranges and hit indices (F, A) of frames of beams, each beam at its own pose and pitch.

    ``base_poses`` (F, A, 3) and ``pitch`` (F, A) are per beam; each beam walks the
    world's grid (:meth:`~mssr_drake.world.RobotGeometry.cast_laser`: the rays made and
    cast in one compiled pass, as :func:`~mssr_drake.raycast.cast_rays` casts them; the
    fans' broad phase, :func:`~mssr_drake.raycast.cast_fans`, finds the same at a tenth of
    the speed even in a room of 60 primitives). Also returns the beams' world origins and
    unit directions, (F, A, 3) each.
    """
    F, A = pitch.shape
    base_poses = np.broadcast_to(base_poses, (F, A, 3))
    return geometry.cast_laser(world.primitives, base_poses, pitch, angles[None, :],
                               2 * max_range)


def sample_frames(world: World, params, geometry: RobotGeometry, count: int, rng, *,
                  speed: float = 0.3, turn_rate: float = 0.5, drive: int = 27):
    """``count`` B0 frames' words (count, A) as the simulated LMS makes them on a robot that
    drives about ``world``'s free space: runs of ``drive`` frames, each from a random free
    pose, at ``speed`` [m/s] and a random turn rate up to ``turn_rate`` [rad/s], one frame
    per :func:`~mssr_drake.lms.min_frame_period`, the mount sweeping its pitch range over
    81 frames, with the scanner's range noise: real scans, in order, for the codec's
    checks and benchmarks."""
    from mssr_drake.lms import beam_angles, encode_ranges, min_frame_period

    angles = beam_angles(params)
    dt = min_frame_period(params)
    lo, hi = world.xy_bounds()
    lo_pitch, hi_pitch = np.radians([params.pitch_min_deg, params.pitch_max_deg])
    words = np.empty((count, angles.size), np.uint16)
    pose = None
    for k in range(count):
        if k % drive == 0:
            pose = None
            while pose is None:
                xy = rng.uniform(lo, hi)
                if world.contains(np.array([[xy[0], xy[1], 0.3]]))[0] < 0:
                    pose = np.array([xy[0], xy[1], rng.uniform(-np.pi, np.pi)])
            omega, phase = rng.uniform(-turn_rate, turn_rate), rng.uniform(0, 2)
        ahead = pose + dt * np.array([speed * np.cos(pose[2]), speed * np.sin(pose[2]), omega])
        if world.contains(np.array([[ahead[0], ahead[1], 0.3]]))[0] < 0:
            pose = ahead
        else:
            pose = pose + np.array([0.0, 0.0, np.pi])  # a wall ahead: turn about
        u = np.mod(phase + k / 80.0, 2.0)            # up and down the pitch range
        pitch = lo_pitch + (hi_pitch - lo_pitch) * (u if u < 1 else 2 - u)
        ranges, hit, _, _ = cast_frames(world, pose[None, None], np.full((1, angles.size), pitch),
                                        angles, geometry, params.max_range)
        reflective = np.where(hit[0] >= 0, world.reflective[np.maximum(hit[0], 0)], False)
        words[k] = encode_ranges(ranges[0], reflective, params,
                                 noise=params.range_noise_std * rng.standard_normal(angles.size))[0]
    return words
