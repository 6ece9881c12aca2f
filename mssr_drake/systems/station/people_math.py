"""People walking in the simulated building: their motion and what the sensors see of them
(no Drake system; :mod:`mssr_drake.systems.station.people` is the system).

Each person is an upright cylinder (``PeopleParams.radius``, ``height``) that walks a path
on the world's floor plan from one point to the next — random free points of the world, or
the waypoints it was given — at its own preferred speed, pausing at each. Where people meet
(and meet the robot, unless they do not give way) they steer by the social force model
(Helbing & Molnár, "Social force model for pedestrian dynamics", Phys. Rev. E 51, 1995): each
takes up its desired velocity over a relaxation time, and is pushed by the others with the
interaction force of Moussaïd et al., "Experimental study of the behavioural mechanisms
underlying self-organization in human crowds", Proc. R. Soc. B 276 (2009) — the one
PySocialForce (the crowd-navigation benchmarks' walkers) uses by default, with its constants:
a repulsion along the interaction direction and a turn to its side, so that two people meeting
head on step aside rather than stop. ``benchmarks/check_social_force.py`` checks it against
PySocialForce's own ``SocialForce``.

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
#: Moussaïd et al. (2009)'s interaction, PySocialForce's ``social_force`` defaults: the
#: factor [m/s²], λ (the weight of the velocity difference in the interaction direction
#: D = λ(v_j − v_i) + e_ji), γ (B = γ‖D‖ [m]), n and n′ (the angular widths of the turning
#: and of the slowing down).
INTERACTION_FACTOR = 5.1
INTERACTION_LAMBDA = 2.0
INTERACTION_GAMMA = 0.35
INTERACTION_N = 2.0
INTERACTION_N_PRIME = 3.0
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


def social_force(positions, velocities, desired, others=None, other_velocities=None,
                 other_offsets=None, *, relaxation=RELAXATION_TIME):
    """Each person's acceleration (n, 2) [m/s²]: towards its ``desired`` velocity (n, 2)
    over the relaxation time, and Moussaïd et al. (2009)'s interaction with every other
    person and with ``others`` (m, 2) moving at ``other_velocities`` (the robot, where people
    give way to it), each of those reached ``other_offsets`` (m,) [m] nearer than its centre
    (the robot's size and margin beyond a person's).

    For person i and another j at distance d, e from j to i, the interaction direction is
    t = D/‖D‖ with D = λ(v_j − v_i) + e, B = γ‖D‖, θ the angle from e to t (wrapped; the
    source leaves the difference of two atan2 unwrapped), and the force
    factor·exp(−d/B)·[exp(−(n′Bθ)²)·t − sign(θ)·exp(−(nBθ)²)·t⊥], t⊥ t turned left."""
    p = np.asarray(positions, float).reshape(-1, 2)
    v = np.asarray(velocities, float).reshape(-1, 2)
    n = len(p)
    a = (np.asarray(desired, float).reshape(-1, 2) - v) / relaxation
    q_others = np.zeros((0, 2)) if others is None else np.asarray(others, float).reshape(-1, 2)
    vq_others = (np.zeros_like(q_others) if other_velocities is None
                 else np.asarray(other_velocities, float).reshape(-1, 2))
    offsets = np.concatenate([np.zeros(n), np.zeros(len(q_others)) if other_offsets is None
                              else np.asarray(other_offsets, float).reshape(-1)])
    q = np.vstack([p, q_others])
    vq = np.vstack([v, vq_others])
    diff = p[:, None, :] - q[None, :, :]                   # from each other to each person
    length = np.hypot(diff[..., 0], diff[..., 1])
    pair = length > 1e-9
    pair[np.arange(n), np.arange(n)] = False
    e = np.divide(diff, length[..., None], out=np.zeros_like(diff), where=pair[..., None])
    D = INTERACTION_LAMBDA * (vq[None, :, :] - v[:, None, :]) + e
    norm = np.hypot(D[..., 0], D[..., 1])
    pair &= norm > 1e-12
    t = np.divide(D, norm[..., None], out=np.zeros_like(D), where=pair[..., None])
    B = INTERACTION_GAMMA * norm
    theta = np.arctan2(t[..., 1], t[..., 0]) - np.arctan2(e[..., 1], e[..., 0])
    theta = (theta + math.pi) % (2 * math.pi) - math.pi
    d = np.maximum(length - offsets[None, :], 0.0)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        base = np.where(pair, -d / np.where(pair, B, 1.0), -np.inf)
        slow = np.exp(base - np.square(INTERACTION_N_PRIME * B * theta))
        turn = -np.sign(theta) * np.exp(base - np.square(INTERACTION_N * B * theta))
    left = np.stack([-t[..., 1], t[..., 0]], axis=-1)
    force = slow[..., None] * t + turn[..., None] * left
    return a + INTERACTION_FACTOR * np.sum(np.where(pair[..., None], force, 0.0), axis=1)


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
