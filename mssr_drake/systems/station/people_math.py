"""People walking in the simulated building: their motion and what the sensors see of them
(no Drake system; :mod:`mssr_drake.systems.station.people` is the system).

Each person is an upright cylinder (``PeopleParams.radius``, ``height``) that walks a path
on the world's floor plan from one point to the next — random free points of the world, or
the waypoints it was given — at its own preferred speed, pausing at each. Where people meet
(and meet the robot, unless they do not give way) they steer by the social force model:
Helbing & Molnár, "Social force model for pedestrian dynamics", Phys. Rev. E 51 (1995),
with the exponential repulsion and the constants of PySocialForce's defaults (τ = 0.5 s, a
person's repulsion 2.1 m/s² over σ = 0.3 m) that IR-SIM's crowds and the crowd-navigation
benchmarks use.

The casting is analytic: a beam meets a person's side where its plan-view line crosses the
circle, within the cylinder's height (or the top disc), each beam against each person at
the beam's own time (a person at 1.4 m/s walks 2 cm in one LMS frame).
"""

import math

import numpy as np

from mssr_drake.grid_search import astar, dilate, smooth_path

#: The social force's relaxation time τ [s]: how fast a person takes up its desired
#: velocity (Helbing & Molnár 1995; PySocialForce's ``tau``).
RELAXATION_TIME = 0.5
#: The repulsion between two people (and a person and the robot): A·exp((r_ij − d_ij)/B)
#: along the line between them, A [m/s²] and B [m] (PySocialForce's ped_repulsive_force
#: v0 = 2.1, sigma = 0.3).
REPULSION = 2.1
REPULSION_RANGE = 0.3
#: Others farther than this [m] exert no force (exp(−10) of the contact force).
INTERACTION_RANGE = 3.0
#: A person's speed is capped at this factor of its preferred speed (Helbing & Molnár's
#: v_max = 1.3 v⁰).
MAX_SPEED_FACTOR = 1.3
#: A corner of the path is passed within this distance [m]; its end is reached within
#: ARRIVED.
WAYPOINT_REACHED = 0.3
ARRIVED = 0.1


def walkable(occupied: np.ndarray, resolution: float, radius: float) -> np.ndarray:
    """The cells a person of ``radius`` [m] may stand in: not within ``radius`` of an
    occupied cell."""
    return ~dilate(np.asarray(occupied, bool), radius / resolution + 0.5)


def plan_walk(free: np.ndarray, origin, resolution: float, start_xy, goal_xy):
    """The path (k, 2) [m] a person walks from ``start_xy`` to ``goal_xy`` on the ``free``
    cells (A*, then straightened where the line of sight is free); None if there is none."""
    ij = []
    for xy in (start_xy, goal_xy):
        i = int(math.floor((xy[1] - origin[1]) / resolution))
        j = int(math.floor((xy[0] - origin[0]) / resolution))
        if not (0 <= i < free.shape[0] and 0 <= j < free.shape[1]):
            return None
        ij.append((i, j))
    blocked = ~free
    cells = astar(blocked, np.ones(free.shape), ij[0], ij[1])
    if cells is None:
        return None
    cells = smooth_path(blocked, cells)
    xy = np.array([[origin[0] + (j + 0.5) * resolution, origin[1] + (i + 0.5) * resolution]
                   for i, j in cells])
    xy[0], xy[-1] = start_xy, goal_xy
    return xy


def social_force(positions, velocities, desired, radii, others, other_radii, *,
                 relaxation=RELAXATION_TIME, strength=REPULSION, reach=REPULSION_RANGE):
    """Each person's acceleration (n, 2) [m/s²]: towards its ``desired`` velocity (n, 2)
    over the relaxation time, and away from every other person and from ``others`` (m, 2)
    (the robot, where people give way to it) by the exponential repulsion."""
    p = np.asarray(positions, float).reshape(-1, 2)
    a = (np.asarray(desired, float) - np.asarray(velocities, float)) / relaxation
    q = np.vstack([p, np.asarray(others, float).reshape(-1, 2)])
    r = np.concatenate([np.asarray(radii, float), np.asarray(other_radii, float)])
    d = p[:, None, :] - q[None, :, :]                      # from each other to each person
    dist = np.hypot(d[..., 0], d[..., 1])
    n = len(p)
    self_pair = np.zeros(dist.shape, bool)
    self_pair[np.arange(n), np.arange(n)] = True
    near = (dist < INTERACTION_RANGE) & ~self_pair & (dist > 1e-9)
    push = np.where(near, strength * np.exp((r[:n, None] + r[None, :] - dist) / reach), 0.0)
    unit = np.divide(d, dist[..., None], out=np.zeros_like(d), where=dist[..., None] > 1e-9)
    return a + np.sum(push[..., None] * unit, axis=1)


def keep_clear_of(positions, velocities, robot_xy, keep: float, dt: float,
                  speeds) -> np.ndarray:
    """``velocities`` (n, 2) of people who give way, so that none steps nearer the robot at
    ``robot_xy`` than ``keep`` [m] (centre to centre): the part of a step towards the robot
    that would take a person inside ``keep`` is turned along the robot's side (it walks round
    the robot), and a
    person the robot came nearer than that steps back, straight away from it, at its own
    ``speeds`` (n,) (the social force alone lets a hurried walker brush past the robot's
    side)."""
    p = np.asarray(positions, float).reshape(-1, 2)
    v = np.array(velocities, float).reshape(-1, 2)
    d = p - np.asarray(robot_xy, float)[:2]
    dist = np.hypot(d[:, 0], d[:, 1])
    unit = np.divide(d, dist[:, None], out=np.zeros_like(d), where=dist[:, None] > 1e-9)
    radial = np.sum(v * unit, axis=1)
    after = p + dt * v - np.asarray(robot_xy, float)[:2]
    entering = (dist >= keep) & (np.hypot(after[:, 0], after[:, 1]) < keep) & (radial < 0)
    # round the robot: the step's part towards it turned along its side — the way the step
    # already leans, or (head on) to the walker's right, as people keep right
    e = np.flatnonzero(entering)
    tangential = v[e] - radial[e, None] * unit[e]
    lean = np.hypot(tangential[:, 0], tangential[:, 1])
    right = np.column_stack([-unit[e, 1], unit[e, 0]])
    along = np.where(lean[:, None] > 1e-3 * np.abs(radial[e, None]),
                     np.divide(tangential, lean[:, None], out=np.zeros_like(tangential),
                               where=lean[:, None] > 0), right)
    v[e] = tangential - radial[e, None] * along
    inside = dist < keep
    tangential = v[inside] - np.sum(v[inside] * unit[inside], axis=1)[:, None] * unit[inside]
    v[inside] = tangential + np.asarray(speeds, float)[inside, None] * unit[inside]
    return v


def cap_speed(velocities, preferred) -> np.ndarray:
    """``velocities`` (n, 2) with each speed at most MAX_SPEED_FACTOR × its ``preferred``."""
    v = np.asarray(velocities, float)
    speed = np.hypot(v[:, 0], v[:, 1])
    limit = MAX_SPEED_FACTOR * np.asarray(preferred, float)
    scale = np.where(speed > limit, limit / np.maximum(speed, 1e-12), 1.0)
    return v * scale[:, None]


def cast_people(origins, directions, centres, radius: float, height: float):
    """Ranges (n,) [m] of rays — ``origins`` (n, 3) or (3,), unit ``directions`` (n, 3) —
    to the nearest of the upright cylinders standing on the floor at ``centres`` (k, 2), or
    per ray (n, k, 2) (each ray's people where they were at its time), of ``radius`` and
    ``height``; inf where a ray meets none. Also each ray's person (−1: none) and the
    outward normal (n, 3) where it meets one."""
    d = np.atleast_2d(np.asarray(directions, float))
    o = np.broadcast_to(np.asarray(origins, float), d.shape)
    n = len(d)
    c = np.asarray(centres, float)
    if c.size == 0 or n == 0:
        return np.full(n, np.inf), np.full(n, -1, np.int64), np.zeros((n, 3))
    c = np.broadcast_to(c if c.ndim == 3 else c[None], (n, c.shape[-2], 2))
    ox = o[:, 0:1] - c[..., 0]                  # (n, k): the origin from each axis
    oy = o[:, 1:2] - c[..., 1]
    dx, dy, dz = d[:, 0:1], d[:, 1:2], d[:, 2:3]
    a = dx * dx + dy * dy
    b = ox * dx + oy * dy
    cc = ox * ox + oy * oy - radius * radius
    with np.errstate(invalid="ignore", divide="ignore"):
        disc = b * b - a * cc
        root = np.sqrt(np.maximum(disc, 0.0))
        t_in = (-b - root) / a
        t_out = (-b + root) / a
    inside = cc <= 0.0                           # the origin within a person's circle
    t_side = np.where(inside, np.where(t_out > 0, 0.0, np.inf), t_in)
    z = o[:, 2:3] + t_side * dz
    side = (disc >= 0) & (a > 1e-18) & (t_side >= 0) & (z >= 0.0) & (z <= height) \
        & ~inside
    t = np.where(side, t_side, np.inf)
    # the top disc, from above
    with np.errstate(invalid="ignore", divide="ignore"):
        t_top = np.broadcast_to(np.where(dz < 0, (height - o[:, 2:3]) / dz, np.inf), t.shape)
        tx, ty = ox + t_top * dx, oy + t_top * dy
    top = (t_top > 0) & (tx * tx + ty * ty <= radius * radius) & (o[:, 2:3] > height)
    t = np.where(top & (t_top < t), t_top, t)
    k = np.argmin(t, axis=1)
    rows = np.arange(n)
    ranges = t[rows, k]
    who = np.where(np.isfinite(ranges), k, -1)
    normal = np.zeros((n, 3))
    hit = np.isfinite(ranges)
    on_top = hit & top[rows, k] & (t_top[rows, k] == ranges)
    reach = np.where(hit, ranges, 0.0)
    px, py = ox[rows, k] + reach * d[:, 0], oy[rows, k] + reach * d[:, 1]
    norm = np.hypot(px, py)
    side_hit = hit & ~on_top & (norm > 0)
    normal[side_hit, 0] = px[side_hit] / norm[side_hit]
    normal[side_hit, 1] = py[side_hit] / norm[side_hit]
    normal[on_top, 2] = 1.0
    return ranges, who, normal


def people_at(states, times, t_state: float) -> np.ndarray:
    """The people's centres (n, k, 2) at each of ``times`` (n,), from their ``states``
    (k, 4: x, y, vx, vy) at ``t_state``, each walking on at its velocity."""
    s = np.asarray(states, float).reshape(-1, 4)
    dt = np.asarray(times, float).reshape(-1, 1, 1) - t_state
    return s[None, :, :2] + dt * s[None, :, 2:4]


def clearances(robot_xy, robot_radius: float, people_xy, radius: float) -> np.ndarray:
    """The gap [m] between the robot's footprint circle and the nearest person at each
    sample: ``robot_xy`` (T, 2), ``people_xy`` (T, k, 2); inf without people (negative: in
    contact)."""
    p = np.asarray(people_xy, float)
    if p.size == 0:
        return np.full(len(robot_xy), np.inf)
    d = np.hypot(*(p - np.asarray(robot_xy, float)[:, None, :]).transpose(2, 0, 1))
    return d.min(axis=1) - robot_radius - radius
