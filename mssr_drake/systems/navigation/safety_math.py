"""The safety limits' math (docs/paper.md, interpretations): the free distance ahead, and
the speed and acceleration limits (no Drake system)."""

import math

import numpy as np
from numba import njit

from mssr_drake.numeric import as_points_xy
from mssr_drake.scenario import NavigationParams, RobotParams


def in_body_frame(pose, points_W) -> np.ndarray:
    """World points (n, 2) in the base frame of the robot at ``pose`` (x, y, θ)."""
    rel = np.asarray(points_W, float).reshape(-1, 2) - (pose[0], pose[1])
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return np.column_stack([rel @ (c, s), rel @ (-s, c)])


def free_distance_ahead(pose, obstacles_W, *, half_width: float, front: float) -> float:
    """The distance [m] from the body's front to the nearest obstacle point in the strip of
    ``half_width`` ahead of it (inf if none). ``front``: the body's front from the base origin;
    a point beside the body (behind its front) is not ahead."""
    return free_distances(pose, obstacles_W, half_width=half_width, front=front)[0]


def free_distance_along_arc(pose, obstacles_W, *, half_width: float, front: float,
                            curvature: float) -> float:
    """:func:`free_distance_ahead` along the arc the robot drives on (``curvature`` ω/v
    [1/m]): the arc length from the body's front to the nearest obstacle point in the band
    of ``half_width`` about the arc, up to half a turn (inf if none). A robot turning
    toward a wall meets it on its arc long before the wall is in the strip straight ahead."""
    return free_distances(pose, obstacles_W, half_width=half_width, front=front,
                          curvature=curvature)[1]


def free_distances(pose, obstacles_W, *, half_width: float, front: float,
                   curvature: float = 0.0) -> tuple[float, float]:
    """(:func:`free_distance_ahead`, :func:`free_distance_along_arc` on ``curvature``) in one
    compiled pass over the points (the arbiter asks both at every period: a dozen numpy
    calls each took a tenth of its time); the arc's is the straight one below a curvature of
    1e-3 /m."""
    return _free_distances(as_points_xy(obstacles_W), float(pose[0]), float(pose[1]),
                           float(pose[2]), float(half_width), float(front), float(curvature))


@njit(cache=True)
def _free_distances(points, x0, y0, theta, half_width, front, curvature):
    c, s = math.cos(theta), math.sin(theta)
    straight = abs(curvature) < 1e-3
    radius = 1.0 / curvature if not straight else 0.0
    sign = 1.0 if radius > 0 else (-1.0 if radius < 0 else 0.0)
    ahead, arc_min = math.inf, math.inf
    for i in range(points.shape[0]):
        rx, ry = points[i, 0] - x0, points[i, 1] - y0
        x, y = rx * c + ry * s, rx * -s + ry * c
        if x > front and abs(y) <= half_width and x < ahead:
            ahead = x
        if not straight:
            # the angle turned about the turn's centre (0, radius) to reach the point, and
            # its distance from the centre
            turned = math.atan2(x * sign, sign * (radius - y))
            r = math.hypot(x, radius - y)
            arc = turned * abs(radius)
            if abs(r - abs(radius)) <= half_width and turned > 0 and turned <= math.pi \
                    and arc > front and arc < arc_min:
                arc_min = arc
    ahead = ahead - front if ahead < math.inf else math.inf
    if straight:
        return ahead, ahead
    return ahead, (arc_min - front if arc_min < math.inf else math.inf)


def body_distances(points_B, *, front: float, rear: float, half_width: float) -> np.ndarray:
    """Each point's signed distance [m] to the body's plan-view rectangle (``rear`` ≤ x ≤
    ``front``, |y| ≤ ``half_width`` in the base frame): negative inside."""
    x, y = points_B[..., 0], points_B[..., 1]
    dx = np.maximum(np.maximum(rear - x, x - front), 0.0)
    dy = np.maximum(np.abs(y) - half_width, 0.0)
    inside = np.minimum(np.minimum(x - rear, front - x), half_width - np.abs(y))
    return np.where((dx > 0) | (dy > 0), np.hypot(dx, dy), -inside)


#: A point is nearer the body after a turn's sweep when its distance fell by this [m].
NEARER = 1e-6


def free_distance_behind(pose, points_W, *, front: float, rear: float, half_width: float,
                         margin: float) -> float:
    """How far [m] the body can back straight out before it comes within ``margin`` of a
    point in the strip its rear sweeps, or nearer than ``margin`` and than the body now is
    to anything, of a point beside that strip (inf where nothing limits it). Straight back,
    a point beside the body keeps its distance: a wall the robot backs along is no bar. A
    point inside the body is not counted (the pose or the sensing is off there)."""
    points_B = in_body_frame(pose, points_W)
    x, y = points_B[:, 0], points_B[:, 1]
    now = body_distances(points_B, front=front, rear=rear, half_width=half_width)
    outside = now >= 0.0
    if not outside.any():
        return math.inf
    dy = np.maximum(np.abs(y) - half_width, 0.0)
    # (beside the strip: kept off as far as the body is now from the nearest, at most margin
    # — less NEARER: a wall along the side is as near behind as beside)
    keep = np.where(dy == 0.0, margin, min(margin, now[outside].min().item() - NEARER))
    # (on the rear face's line: into the body from within the strip, beside it from without)
    behind = outside & (dy < keep) & ((x < rear) | ((x == rear) & (dy == 0.0)))
    if not behind.any():
        return math.inf
    limit = rear - x[behind] - np.sqrt(keep[behind] ** 2 - dy[behind] ** 2)
    return max(0.0, limit.min().item())


def turn_sweeps_into(pose, obstacles_W, v: float, omega: float, horizon: float, *, front: float,
                     rear: float, half_width: float, margin: float, steps: int = 6) -> bool:
    """Whether driving (v, ω) for up to ``horizon`` [s] brings the body within ``margin`` of
    a sensed point, and nearer it than the body is now. A turn sweeps the body's corners
    round its circle: turning in place beside a post, a corner meets what the stop zone
    (the strip ahead) does not see. (The body's pose along the arc at ``steps`` times up to
    ``horizon``; one compiled pass over the points within reach.)"""
    if omega == 0.0:
        return False
    reach = math.hypot(max(front, -rear), half_width) + abs(v) * horizon + margin
    points = as_points_xy(obstacles_W)
    # (nearer by a micrometre: a slow turn's look-ahead moves a corner a few hundredths of a
    # millimetre, and a coarser tolerance let it creep in step by step)
    return _sweeps_into(points, float(pose[0]), float(pose[1]), float(pose[2]), reach * reach,
                        float(v), float(omega), float(horizon), int(steps), front, rear,
                        half_width, margin, NEARER)


@njit(cache=True)
def _arc_poses(v, omega, horizon, steps):
    """The body's offset (dx, dy) and turn (cos, sin) along the arc at ``steps`` times
    evenly up to ``horizon`` (numpy's linspace's times)."""
    step = (horizon - horizon / steps) / (steps - 1) if steps > 1 else 0.0
    dx, dy = np.zeros(steps), np.zeros(steps)
    ct, st = np.empty(steps), np.empty(steps)
    for k in range(steps):
        t = k * step + horizon / steps if k < steps - 1 else horizon
        turned = omega * t
        ct[k], st[k] = math.cos(turned), math.sin(turned)
        if abs(v) > 1e-9:
            dx[k], dy[k] = v * st[k] / omega, v * (1 - ct[k]) / omega
    return dx, dy, ct, st


@njit(cache=True)
def _body_distance(x, y, front, rear, half_width):
    """:func:`body_distances` of one point."""
    dx = max(max(rear - x, x - front), 0.0)
    dy = max(abs(y) - half_width, 0.0)
    if dx > 0 or dy > 0:
        return math.hypot(dx, dy)
    return -min(min(x - rear, front - x), half_width - abs(y))


@njit(cache=True)
def _sweeps_into(points, x0, y0, theta, reach2, v, omega, horizon, steps, front, rear,
                 half_width, margin, nearer):
    dx, dy, ct, st = _arc_poses(v, omega, horizon, steps)
    c, s = math.cos(theta), math.sin(theta)
    for i in range(points.shape[0]):
        rx, ry = points[i, 0] - x0, points[i, 1] - y0
        x, y = rx * c + ry * s, rx * -s + ry * c
        if x * x + y * y > reach2:
            continue
        now = _body_distance(x, y, front, rear, half_width)
        for k in range(dx.shape[0]):
            px, py = x - dx[k], y - dy[k]
            later = _body_distance(ct[k] * px + st[k] * py, -st[k] * px + ct[k] * py, front,
                                   rear, half_width)
            if later < margin and later < now - nearer:
                return True
    return False


def limit_twist(v, omega, previous, dt, params: NavigationParams, robot: RobotParams, *,
                braking: bool = False):
    """(v, ω) within the robot's speed limits and ``params``' accelerations from ``previous``;
    ``braking`` (stopping for something in the way): the speed comes down toward zero at
    ``params.braking_deceleration`` (never slower than the acceleration limit)."""
    v = min(max(v, -robot.max_linear_speed), robot.max_linear_speed)
    omega = min(max(omega, -robot.max_angular_speed), robot.max_angular_speed)
    dv, dw = params.max_linear_acceleration * dt, params.max_angular_acceleration * dt
    if braking and abs(v) < abs(previous[0]) and v * previous[0] >= 0.0:
        brake = max(params.braking_deceleration, params.max_linear_acceleration) * dt
        v = min(max(v, previous[0] - brake), previous[0] + brake)
    else:
        v = min(max(v, previous[0] - dv), previous[0] + dv)
    omega = min(max(omega, previous[1] - dw), previous[1] + dw)
    return v, omega
