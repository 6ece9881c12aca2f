"""The simulated sonar ring's math (§4, fig. 7): no Drake system.

Each ranger's beam is a cone, cast as a grid of rays against the world; the
first echo is the nearest ray that returns one. A ray that meets a surface more
obliquely than the critical incidence reflects the ping away and returns an
echo only by chance, so an oblique wall can be missed, as real sonar does.
The ground is not ranged (a ranger is mounted and gain-limited not to see it).
"""

import math

import numpy as np

from mssr_drake.raycast import HALFSPACE, Primitives, cast_rays, surface_normal
from mssr_drake.scenario import SonarParams


def cone_directions(params: SonarParams) -> np.ndarray:
    """(k, 3) unit ray directions of one ranger's beam in its own frame (x along the axis)."""
    az = np.radians(np.linspace(-params.cone_half_angle_deg, params.cone_half_angle_deg,
                                max(1, params.rays_azimuth)))
    el = np.radians(np.linspace(-params.cone_half_angle_vertical_deg,
                                params.cone_half_angle_vertical_deg, max(1, params.rays_elevation)))
    if params.rays_azimuth == 1:
        az = np.zeros(1)
    if params.rays_elevation == 1:
        el = np.zeros(1)
    A, E = np.meshgrid(az, el)
    d = np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], axis=-1)
    return d.reshape(-1, 3)


def obstacles_for_sonar(prims: Primitives, floor_height: float = 0.02) -> Primitives:
    """The primitives a ranger sees: all but the ground (half-spaces, and what lies below
    ``floor_height``)."""
    top = prims.p_WG[:, 2] + np.abs(prims.half[:, 2])
    keep = (prims.kind != HALFSPACE) & (top > floor_height)
    return Primitives(prims.kind[keep], prims.R_WG[keep], prims.p_WG[keep], prims.half[keep])


def sonar_range(prims: Primitives, origin_W, directions_W, params: SonarParams, uniform,
                noise: float = 0.0, people=None) -> float:
    """One ranging: the nearest echo [m] (whole resolution steps, at least min_range), or
    NaN when no ray within max_range returns one. ``uniform`` (k,) in [0, 1) decides the
    oblique rays' echoes; ``noise`` [m] is added before rounding. ``people``: (ranges (k,),
    normals (k, 3)) of the rays to the people in the world
    (:func:`~mssr_drake.systems.station.people_math.cast_people`), or None."""
    ranges, hit = cast_rays(prims, origin_W, directions_W, max_range=params.max_range)
    person = np.zeros(len(ranges), bool)
    if people is not None:
        person = np.asarray(people[0]) < np.where(hit >= 0, ranges, np.inf)
        person &= np.asarray(people[0]) <= params.max_range
        ranges = np.where(person, people[0], ranges)
    found = np.flatnonzero(np.isfinite(ranges) & ((hit >= 0) | person))
    if not len(found):
        return math.nan
    # The nearest ray that echoes: the rays by range, each one's incidence in turn (the
    # first or second usually does).
    critical = math.cos(math.radians(params.critical_incidence_deg))
    uniform = np.broadcast_to(np.asarray(uniform, float), ranges.shape)
    origin = np.asarray(origin_W, float).reshape(-1, 3)
    one_origin = len(origin) == 1
    for k in found[np.argsort(ranges[found], kind="stable")].tolist():
        r_k, d = ranges[k].item(), directions_W[k].tolist()
        o = origin[0 if one_origin else k].tolist()
        n = (people[1][k].tolist() if person[k] else
             surface_normal(prims, int(hit[k]), [o[i] + r_k * d[i] for i in range(3)]))
        if abs(n[0] * d[0] + n[1] * d[1] + n[2] * d[2]) >= critical \
                or uniform[k] < params.oblique_echo_probability:
            r = max(params.min_range, round((r_k + float(noise)) / params.resolution)
                    * params.resolution)
            return r if r <= params.max_range else math.nan
    return math.nan


def ranger_rays_W(pose, position_B, yaw_B: float, directions_S):
    """(origin (3,), directions (m, 3)) in the world of a ranger at ``position_B`` (x, y, z)
    and ``yaw_B`` on a base at ``pose`` (x, y, θ), its beam's rays ``directions_S`` (m, 3)
    in its own frame (:func:`cone_directions`)."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    p = position_B
    origin = np.array([pose[0] + c * p[0] - s * p[1], pose[1] + s * p[0] + c * p[1], p[2]])
    yaw = pose[2] + yaw_B
    cy, sy = math.cos(yaw), math.sin(yaw)
    d = directions_S
    directions = np.column_stack([cy * d[:, 0] - sy * d[:, 1], sy * d[:, 0] + cy * d[:, 1],
                                  d[:, 2]])
    return origin, directions
