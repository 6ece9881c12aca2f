"""Obstacle avoidance by potential field: the math (§4, fig. 7–8; docs/paper.md: §4 and
the errata).

The obstacles are what the sensors see now: the laser's latest frame (the far
ones) and each ultrasonic ranger's latest echo (the near ones, at the front
and the sides), placed in the world by the pose estimate at their times. Only
those within ±60° of the heading count (the rangers look forward and aside).

    (13) V_att = −k_att [(X − X_g) cos θ_g + (Y − Y_g) sin θ_g] = k_att · distance to the goal
    (14) ω = −k_att (θ − θ_g),  θ_g = atan2(Y_g − Y, X_g − X)
    (15) V_rep^i = ½ k_rep (1/d_i − 1/d_0) / d_i²  if d_i < d_0, else 0
    (16) ω = −k_att (θ − θ_obs),  θ_obs = θ_g turned 60° away from the obstacle's side

(docs/paper.md, errata: θ_obs uses the goal direction; every command is saturated to the
robot's limits.) d_i is measured from the body (its footprint circle); only
obstacles nearer than the goal count (one beyond it is not in the way, and at
the goal, where atan2 of a zero offset is arbitrary, nothing does). The
linear speed is V_att − Σ V_rep, saturated to [0, v_max] and scaled by the
cosine of the heading error (no driving on while turned away). A local
minimum — the field active and the goal no closer by ``stall_progress`` over
``stall_time`` — is flagged for the planner, which replans around what the
sensors saw.
"""

import math

import numpy as np
from numba import njit

from mssr_drake.numeric import ARRAY, FLOAT, wrap_angle
from mssr_drake.scenario import NavigationParams, RobotParams


def potential_field_command(pose, goal_xy, obstacles_W, params: NavigationParams,
                            robot: RobotParams, body_radius: float) -> dict:
    """Eq. 13–16 for one pose. Returns v, omega, active (an obstacle within d_0 in view),
    distance (the nearest in view, from the body; inf if none), bearing (its direction
    in the robot's frame)."""
    pose = np.asarray(pose, float)
    goal_xy = np.asarray(goal_xy, float)
    to_goal = goal_xy - pose[:2]
    theta_goal = math.atan2(to_goal[1], to_goal[0])
    v_att = params.k_att * math.hypot(*to_goal)                                  # eq. 13
    obstacles_W = np.asarray(obstacles_W, float).reshape(-1, 2)
    rel = obstacles_W - pose[:2]
    centre_distance = np.hypot(rel[:, 0], rel[:, 1])
    d = centre_distance - body_radius
    bearing = wrap_angle(np.arctan2(rel[:, 1], rel[:, 0]) - pose[2], ARRAY)
    # In view: within ±60° of the heading, and nearer than the goal (an obstacle beyond the
    # goal is not in the way; and at the goal there is nothing to avoid).
    view = (np.abs(bearing) < math.radians(params.field_of_view_deg)) \
        & (centre_distance < math.hypot(*to_goal))
    distance, nearest_bearing = math.inf, 0.0
    if view.any():
        k = int(np.argmin(np.where(view, d, np.inf)))
        distance, nearest_bearing = float(d[k]), float(bearing[k])
    active = distance < params.d_0
    if active:
        near = view & (d < params.d_0)
        dd = np.maximum(d[near], 1e-3)
        v_rep = float(np.sum(0.5 * params.k_rep * (1 / dd - 1 / params.d_0) / dd**2))  # eq. 15
        steer = math.radians(params.steer_deg)
        # (docs/paper.md, errata: θ_obs from the goal direction, turned away from the
        # obstacle's side of it — of the goal direction, not of the heading: with the robot
        # turned away from the goal and the obstacle between, the heading's side would
        # steer it into the obstacle, and the stop zone would hold it there)
        side = wrap_angle(float(bearing[k]) + float(pose[2]) - theta_goal, FLOAT)
        theta_target = theta_goal + (steer if side < 0 else -steer)
    else:
        v_rep = 0.0
        theta_target = theta_goal
    error = wrap_angle(float(pose[2]) - theta_target, FLOAT)
    omega = -params.k_att * error                                                # eq. 14 / 16
    v = min(max(v_att - v_rep, 0.0), robot.max_linear_speed) * max(0.0, math.cos(error))
    omega = min(max(omega, -robot.max_angular_speed), robot.max_angular_speed)
    return {"v": v, "omega": omega, "active": active, "distance": distance,
            "bearing": nearest_bearing}


def sonar_point_W(r: float, pose, position_B, yaw_B: float) -> tuple[float, float]:
    """World (x, y) of a ranger's echo at range ``r`` along its axis, the ranger at
    ``position_B`` (x, y) and ``yaw_B`` on the base at ``pose`` (x, y, θ) when it was measured;
    (NaN, NaN) for no echo (``r`` NaN) or a pose not known. In Python floats."""
    x, y, theta = pose
    if not (math.isfinite(r) and math.isfinite(x + y + theta)):
        return math.nan, math.nan
    c, s = math.cos(theta), math.sin(theta)
    px, py = position_B[0], position_B[1]
    yaw = theta + yaw_B
    return x + c * px - s * py + r * math.cos(yaw), y + s * px + c * py + r * math.sin(yaw)


def point_velocities(points_W, times, points_then, times_then, *, max_speed: float,
                     min_interval: float, neighbour_span: float = 0.25,
                     about=None, rigid_radius: float = 0.0) -> np.ndarray:
    """Each laser point's velocity [m/s] (n, 2), from the nearest points of an earlier
    frame of the same scene (scene flow by nearest neighbour, normal to the surface: a
    wall's points, sampled elsewhere along it as the robot drives, stand still; a person's
    have moved). The surface there is the line through the two nearest earlier points
    (along it, no motion can be seen: the aperture problem). NaN where those lie farther
    than ``neighbour_span`` [m] apart (a surface sampled too sparsely to tell: a wall seen at
    a grazing angle), are less than ``min_interval`` [s] older, or farther than
    ``max_speed`` × the interval (a surface the earlier frame did not see). ``times``,
    ``times_then``: each point's [s].

    ``about`` (x, y): the frames' common turn about that point is taken out first — the
    small turn that best explains every point's motion (a robust fit, Cauchy-weighted: most
    of what a laser sees stands still, and the pose that placed the two frames is off by a
    little while the robot turns, more the farther a point). A turn only: a shift would be
    fitted, along a corridor, on a person walking down it alone (the walls say nothing
    along their length), and a robot's shift between two frames is off by millimetres.

    ``rigid_radius`` > 0 [m]: each point's whole velocity instead, the one translation that
    best explains the normal flows of the points within that radius (:func:`rigid_motion`:
    a person's front is curved, its normals span both directions, and a walker crossing the
    line of sight is seen crossing it; a wall's are parallel, and it keeps its normal flow).
    A point whose own flow could not be told gets its neighbours' motion."""
    points_W = np.asarray(points_W, float).reshape(-1, 2)
    points_then = np.asarray(points_then, float).reshape(-1, 2)
    velocities = np.full(points_W.shape, np.nan)
    if not len(points_W) or not len(points_then):
        return velocities
    if len(points_then) < 2:
        return velocities
    j, k, nearest = nearest_two(points_W, points_then)
    interval = np.asarray(times, float) - np.asarray(times_then, float)[j]
    tangent = points_then[k] - points_then[j]
    span = np.hypot(tangent[:, 0], tangent[:, 1])
    ok = (interval >= min_interval) & (nearest <= (max_speed * interval) ** 2) \
        & (span > 1e-9) & (span <= neighbour_span)
    tangent /= np.maximum(span, 1e-9)[:, None]
    moved = points_W - points_then[j]
    moved = moved - np.einsum("ij,ij->i", moved, tangent)[:, None] * tangent
    normal = np.column_stack([-tangent[:, 1], tangent[:, 0]])
    if about is not None and np.count_nonzero(ok) >= COMMON_MOTION_MIN_POINTS:
        rel = points_W - np.asarray(about, float)[:2]
        lever = normal[:, 1] * rel[:, 0] - normal[:, 0] * rel[:, 1]   # n · (dθ ẑ × r) / dθ
        turn = _common_turn(lever[ok], np.einsum("ij,ij->i", moved, normal)[ok])
        moved = moved - (turn * lever)[:, None] * normal
    if rigid_radius > 0:
        flow = np.einsum("ij,ij->i", moved, normal)
        flow[ok] /= interval[ok]
        return rigid_motion(points_W, normal, flow, ok, rigid_radius)
    velocities[ok] = moved[ok] / interval[ok, None]
    return velocities


def nearest_two(points, candidates):
    """For each point (n, 2), its nearest and second-nearest of ``candidates`` (m ≥ 2, 2):
    (j, k) their indices and the squared distance to the nearest (the first found of equals
    where they tie), by one compiled pass over the pairs (the n × m offsets in numpy took
    most of a laser frame's scene flow)."""
    return _nearest_two(np.ascontiguousarray(points, np.float64),
                        np.ascontiguousarray(candidates, np.float64))


@njit(cache=True)
def _nearest_two(points, candidates):
    n, m = points.shape[0], candidates.shape[0]
    j, k = np.empty(n, np.int64), np.empty(n, np.int64)
    nearest = np.empty(n)
    for i in range(n):
        x, y = points[i, 0], points[i, 1]
        d1, d2, i1, i2 = math.inf, math.inf, 0, 1
        for q in range(m):
            dx, dy = x - candidates[q, 0], y - candidates[q, 1]
            d = dx * dx + dy * dy
            if d < d1:
                d2, i2, d1, i1 = d1, i1, d, q
            elif d < d2:
                d2, i2 = d, q
        if i1 == i2:            # (every distance infinite or NaN: the first two)
            i1, i2 = 0, 1
        j[i], k[i], nearest[i] = i1, i2, d1
    return j, k, nearest


#: The rigid motion round a point is fitted from no fewer than RIGID_MIN_POINTS normal flows,
#: with a prior of RIGID_PRIOR points' worth of no motion (along a wall, where every normal
#: is the same, the velocity stays the normal flow's, shrunk by a tenth at ten points).
RIGID_MIN_POINTS, RIGID_PRIOR = 3, 1.0


def rigid_motion(points_W, normals, flows, known, radius: float) -> np.ndarray:
    """Each point's velocity (n, 2): the translation u that best explains the normal flows
    ``flows`` (speeds along the unit ``normals``) of the ``known`` points within ``radius``
    of it — Σ (n·u − f)² least, the aperture problem solved over a neighbourhood as
    Lucas–Kanade solves it over an image's window — with a prior of RIGID_PRIOR points of no
    motion; NaN with fewer than RIGID_MIN_POINTS of them."""
    points_W = np.ascontiguousarray(points_W, np.float64).reshape(-1, 2)
    known = np.asarray(known, bool)
    if not known.any():
        return np.full(points_W.shape, np.nan)
    return _rigid_motion(points_W, np.ascontiguousarray(normals[known], np.float64),
                         np.ascontiguousarray(flows[known], np.float64),
                         np.ascontiguousarray(points_W[known]), float(radius) ** 2,
                         float(RIGID_PRIOR), float(RIGID_MIN_POINTS))


@njit(cache=True)
def _rigid_motion(points, normals, flows, known_points, radius2, prior, min_points):
    # each neighbourhood's normal equations, (Σ n nᵀ + prior I) u = Σ n f, summed over the
    # known points in one pass (an n × m matrix of neighbours and its products in numpy
    # took half the scene flow)
    velocities = np.full(points.shape, np.nan)
    for i in range(points.shape[0]):
        x, y = points[i, 0], points[i, 1]
        count = a = b = c = f0 = f1 = 0.0
        for q in range(known_points.shape[0]):
            dx, dy = x - known_points[q, 0], y - known_points[q, 1]
            if dx * dx + dy * dy <= radius2:
                nx, ny, f = normals[q, 0], normals[q, 1], flows[q]
                count += 1.0
                a += nx * nx
                b += nx * ny
                c += ny * ny
                f0 += nx * f
                f1 += ny * f
        if count >= min_points:
            a += prior
            c += prior
            det = a * c - b * b
            velocities[i, 0] = (c * f0 - b * f1) / det
            velocities[i, 1] = (a * f1 - b * f0) / det
    return velocities


#: The frames' common turn is fitted where at least this many points have a flow, with
#: Cauchy weights of scale COMMON_TURN_SCALE [m] (a person's 5 cm and more weigh little), a
#: prior of COMMON_TURN_PRIOR points' worth of no turn (alone in a hall, a person walking
#: across is not taken for a turn), and no more than COMMON_TURN_MAX [rad].
COMMON_MOTION_MIN_POINTS, COMMON_TURN_SCALE = 12, 0.02
COMMON_TURN_PRIOR, COMMON_TURN_MAX = 10.0, 0.05


def _common_turn(lever, flows) -> float:
    """The small turn dθ [rad] whose normal motion ``lever`` · dθ best matches ``flows``
    (each point's displacement along its surface's normal), robustly."""
    return _common_turn_kernel(np.ascontiguousarray(lever, np.float64),
                               np.ascontiguousarray(flows, np.float64))


@njit(cache=True)
def _common_turn_kernel(lever, flows):
    prior = COMMON_TURN_PRIOR * np.median(lever * lever)
    turn = 0.0
    for _ in range(4):                                  # iteratively reweighted
        num = den = 0.0
        for i in range(lever.shape[0]):
            r = (lever[i] * turn - flows[i]) / COMMON_TURN_SCALE
            w = 1.0 / (1.0 + r * r)
            num += w * lever[i] * flows[i]
            den += w * lever[i] * lever[i]
        turn = num / (den + prior)
    return min(max(turn, -COMMON_TURN_MAX), COMMON_TURN_MAX)


def time_to_reach(points_W, velocities, centre, radius: float) -> np.ndarray:
    """When [s] each point, going on at its velocity, comes within ``radius`` of ``centre``
    (0: within it now and not moving away; inf: it passes by, moves away or has no
    velocity)."""
    rel = np.asarray(points_W, float).reshape(-1, 2) - np.asarray(centre, float)[:2]
    u = np.asarray(velocities, float).reshape(-1, 2)
    # |rel + u t| = radius: a t² + 2 b t + c = 0
    a = np.einsum("ij,ij->i", u, u)
    b = np.einsum("ij,ij->i", rel, u)
    c = np.einsum("ij,ij->i", rel, rel) - radius * radius
    disc = b * b - a * c
    with np.errstate(invalid="ignore", divide="ignore"):
        t = (-b - np.sqrt(disc)) / a
    t = np.where((disc >= 0) & (a > 0) & (t >= 0), t, np.inf)
    return np.where(c <= 0, np.where(b < 0, 0.0, np.inf), np.where(np.isnan(t), np.inf, t))


def approach_time(points_W, velocities, centre, radius: float, *, min_speed: float,
                  min_points: int = 3, robot_velocities=()) -> float:
    """When [s] something moving comes within ``radius`` of ``centre``: the robot standing,
    or going on at any of ``robot_velocities`` (each (x, y) [m/s]), whichever is sooner — the
    ``min_points``-th earliest :func:`time_to_reach` of the points moving faster than
    ``min_speed`` [m/s] (a lone point or two, an edge seen askew in a turn, do not stop the
    robot: a person 4 m off is 7 beams at 1°); inf if none. (A person who would pass a robot
    at rest may not pass one that drives on into its way.)"""
    u = np.asarray(velocities, float).reshape(-1, 2)
    moving = np.isfinite(u).all(axis=1) & (np.einsum("ij,ij->i", u, u) > min_speed ** 2)
    if np.count_nonzero(moving) < min_points:
        return math.inf
    points = np.asarray(points_W, float).reshape(-1, 2)[moving]
    t = time_to_reach(points, u[moving], centre, radius)
    for robot_velocity in robot_velocities:
        t = np.minimum(t, time_to_reach(points, u[moving] - np.asarray(robot_velocity,
                                                                      float)[:2],
                                        centre, radius))
    return float(np.partition(t, min_points - 1)[min_points - 1])


def person_gap(points_W, movers_W, pose, radius: float, *, confirm: float, reach: float,
               min_points: int = 3) -> float:
    """The gap [m] from the circle of ``radius`` round the robot at ``pose`` (x, y, θ) to a
    person who was seen moving and stands by it now: the ``min_points``-th nearest of
    ``points_W`` (this frame's) that lie within ``confirm`` of where something was seen
    moving (``movers_W``, earlier frames' moving points: a person who stopped stands where
    it was last seen walking) and ahead of the robot's centre (driving on, the robot would
    come nearer); only the points within ``reach`` of the circle count. inf if fewer."""
    points = np.asarray(points_W, float).reshape(-1, 2)
    movers = np.asarray(movers_W, float).reshape(-1, 2)
    if len(points) < min_points or not len(movers):
        return math.inf
    rel = points - np.asarray(pose[:2], float)
    gap = np.hypot(rel[:, 0], rel[:, 1]) - radius
    ahead = rel[:, 0] * math.cos(pose[2]) + rel[:, 1] * math.sin(pose[2]) > 0.0
    near = ahead & (gap < reach)
    if np.count_nonzero(near) < min_points:
        return math.inf
    offsets = points[near][:, None, :] - movers[None, :, :]
    seen = np.einsum("ijk,ijk->ij", offsets, offsets).min(axis=1) <= confirm * confirm
    if np.count_nonzero(seen) < min_points:
        return math.inf
    return float(np.partition(gap[near][seen], min_points - 1)[min_points - 1])
