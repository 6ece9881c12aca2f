"""The simulated sensors' math: plain functions, no Drake system.

The bounded pose noise of eq. 21–22, the encoders' quantisation, the compass's
magnetic deflection, and what the camera sees (its pinhole model and the line of
sight to each landmark, cast against the world).
"""

import math

import numpy as np

from mssr_drake.numeric import FLOAT, TWO_PI, Ops, namespace, wrap_angle
from mssr_drake.raycast import cast_rays
from mssr_drake.scenario import PoseSensorParams
from mssr_drake.systems.station.people_math import cast_people


def bounded_pose_error(uniform_samples, params: PoseSensorParams):
    """Maps samples u ∈ [0, 1]³ to (ε_X, ε_Y, ε_θ) with |ε| ≤ the bounds (eq. 21)."""
    bounds = np.array([params.noise_bound_position, params.noise_bound_position,
                       params.noise_bound_heading])
    return (2.0 * np.asarray(uniform_samples) - 1.0) * bounds


def encoder_ticks(angle, ticks_per_revolution, xp: Ops | None = None):
    """Whole encoder counts of a wheel angle [rad] (quantisation)."""
    return (xp or namespace(angle)).floor(angle * ticks_per_revolution / TWO_PI)


def magnetic_deflection(xy, zones) -> float:
    """The compass deflection [rad] at ``xy``: each zone's, falling linearly to its radius."""
    total = 0.0
    for zone in zones:
        d = math.hypot(xy[0] - zone["p_W"][0], xy[1] - zone["p_W"][1])
        if d < zone["radius"]:
            total += math.radians(zone["deflection_deg"]) * (1 - d / zone["radius"])
    return total


def focal_length_px(width_px: float, horizontal_fov_deg: float) -> float:
    """The pinhole camera's focal length [px]: half the image over tan(half the field)."""
    return (width_px / 2) / math.tan(math.radians(horizontal_fov_deg) / 2)


def landmarks_in_view(world, pose, camera_offset, params, people=None
                      ) -> list[tuple[int, float]]:
    """(index, bearing φ [rad]) of each of the world's coloured landmarks that a camera at
    ``camera_offset`` (x, y, z in the base frame) on a base at ``pose`` sees: within its
    range and field of view, and with nothing in front of it — ``people`` (centres (k, 2),
    radius, height) too, if any walk in the world."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    cam = np.array([pose[0] + c * camera_offset[0] - s * camera_offset[1],
                    pose[1] + s * camera_offset[0] + c * camera_offset[1], camera_offset[2]])
    half_fov = math.radians(params.horizontal_fov_deg) / 2
    half_vfov = math.radians(params.vertical_fov_deg) / 2
    seen = []
    for j, landmark in enumerate(world.landmarks):
        delta = landmark["p_W"] - cam
        distance = float(np.linalg.norm(delta))
        phi = wrap_angle(math.atan2(delta[1], delta[0]) - float(pose[2]), FLOAT)
        elevation = math.atan2(delta[2], math.hypot(delta[0], delta[1]) * math.cos(phi))
        if distance > params.max_range or abs(phi) > half_fov or abs(elevation) > half_vfov:
            continue
        hit_range, _ = cast_rays(world.primitives, cam[None], (delta / distance)[None],
                                 max_range=distance)
        if hit_range[0] < distance - 0.15:   # something stands in front of it
            continue
        if people is not None and len(people[0]):
            r, _, _ = cast_people(cam, (delta / distance)[None], people[0], people[1],
                                  people[2])
            if r[0] < distance - 0.15:        # someone does
                continue
        seen.append((j, phi))
    return seen
