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
from numba import njit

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


def plan_walk(free: np.ndarray, origin, resolution: float, start_xy, goal_xy, *,
              blocked: np.ndarray | None = None, cost: np.ndarray | None = None):
    """The path (k, 2) [m] a person walks from ``start_xy`` to ``goal_xy`` on the ``free``
    cells (A*, then straightened where the line of sight is free); None if there is none.
    ``blocked`` and ``cost``: ``~free`` and ones, where the caller keeps them (a floor plan
    that does not change)."""
    ij = []
    for xy in (start_xy, goal_xy):
        i = int(math.floor((xy[1] - origin[1]) / resolution))
        j = int(math.floor((xy[0] - origin[0]) / resolution))
        if not (0 <= i < free.shape[0] and 0 <= j < free.shape[1]):
            return None
        ij.append((i, j))
    blocked = ~free if blocked is None else blocked
    cells = astar(blocked, np.ones(free.shape) if cost is None else cost, ij[0], ij[1])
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
    p = _points(positions)
    v = _points(velocities)
    q_others = _NO_POINTS if others is None else _points(others)
    vq_others = (np.zeros_like(q_others) if other_velocities is None
                 else _points(other_velocities))
    offsets = (np.zeros(len(q_others)) if other_offsets is None
               else np.ascontiguousarray(np.asarray(other_offsets, float).reshape(-1)))
    a = np.empty_like(p)
    _social_force(p, v, _points(desired), q_others, vq_others, offsets, float(relaxation), a)
    return a


_NO_POINTS = np.zeros((0, 2))


def _points(xy) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(xy, float).reshape(-1, 2))


@njit(cache=True)
def _social_force(p, v, desired, others, v_others, offsets, relaxation, a):
    # the people j < n, then the others (each ``offsets`` nearer than its centre)
    n, m = p.shape[0], p.shape[0] + others.shape[0]
    for i in range(n):
        ax = (desired[i, 0] - v[i, 0]) / relaxation
        ay = (desired[i, 1] - v[i, 1]) / relaxation
        fx = fy = 0.0
        for j in range(m):
            if j == i:
                continue
            if j < n:
                qx, qy, vqx, vqy, offset = p[j, 0], p[j, 1], v[j, 0], v[j, 1], 0.0
            else:
                qx, qy = others[j - n, 0], others[j - n, 1]
                vqx, vqy, offset = v_others[j - n, 0], v_others[j - n, 1], offsets[j - n]
            ex, ey = p[i, 0] - qx, p[i, 1] - qy                 # from the other to the person
            length = math.hypot(ex, ey)
            if not length > 1e-9:                          # (and NaN: no pair, as numpy's)
                continue
            ex, ey = ex / length, ey / length
            dx = INTERACTION_LAMBDA * (vqx - v[i, 0]) + ex
            dy = INTERACTION_LAMBDA * (vqy - v[i, 1]) + ey
            norm = math.hypot(dx, dy)
            if not norm > 1e-12:
                continue
            tx, ty = dx / norm, dy / norm
            B = INTERACTION_GAMMA * norm
            theta = math.atan2(ty, tx) - math.atan2(ey, ex)
            theta = (theta + math.pi) % (2 * math.pi) - math.pi
            d = max(length - offset, 0.0)
            base = -d / B
            slow = math.exp(base - (INTERACTION_N_PRIME * B * theta) ** 2)
            sign = 1.0 if theta > 0 else (-1.0 if theta < 0 else 0.0)
            turn = -sign * math.exp(base - (INTERACTION_N * B * theta) ** 2)
            fx += slow * tx - turn * ty
            fy += slow * ty + turn * tx
        a[i, 0] = ax + INTERACTION_FACTOR * fx
        a[i, 1] = ay + INTERACTION_FACTOR * fy


def keep_clear_of(positions, velocities, robot_xy, keep: float, dt: float,
                  speeds) -> np.ndarray:
    """``velocities`` (n, 2) of people who give way, so that none steps nearer the robot at
    ``robot_xy`` than ``keep`` [m] (centre to centre): the part of a step towards the robot
    that would take a person inside ``keep`` — this step of ``dt`` or, moving on at the same
    velocity as the people's output does, the next — is turned along the robot's side (it
    walks round the robot), and a
    person the robot came nearer than that steps back, straight away from it, at its own
    ``speeds`` (n,) (the social force alone lets a hurried walker brush past the robot's
    side)."""
    v = _points(velocities).copy()
    robot = np.asarray(robot_xy, float)
    _keep_clear_of(_points(positions), v, float(robot[0]), float(robot[1]), float(keep),
                   float(dt), np.ascontiguousarray(np.broadcast_to(
                       np.asarray(speeds, float), len(v))))
    return v


@njit(cache=True)
def _keep_clear_of(p, v, rx, ry, keep, dt, speeds):
    for i in range(p.shape[0]):
        dx, dy = p[i, 0] - rx, p[i, 1] - ry
        dist = math.hypot(dx, dy)
        ux, uy = (dx / dist, dy / dist) if dist > 1e-9 else (0.0, 0.0)
        radial = v[i, 0] * ux + v[i, 1] * uy
        # (where it would be at the end of the next period too: the people's output moves
        # each on at its velocity until the next update)
        after = min(math.hypot(p[i, 0] + dt * v[i, 0] - rx, p[i, 1] + dt * v[i, 1] - ry),
                    math.hypot(p[i, 0] + 2 * dt * v[i, 0] - rx, p[i, 1] + 2 * dt * v[i, 1] - ry))
        if dist >= keep and after < keep and radial < 0:
            # round the robot: the step's part towards it turned along its side — the way
            # the step already leans, or (head on) to the walker's right, as people keep right
            tx, ty = v[i, 0] - radial * ux, v[i, 1] - radial * uy
            lean = math.hypot(tx, ty)
            if lean > 1e-3 * abs(radial):
                ax, ay = (tx / lean, ty / lean) if lean > 0 else (0.0, 0.0)
            else:
                ax, ay = -uy, ux
            v[i, 0], v[i, 1] = tx - radial * ax, ty - radial * ay
        if dist < keep:
            along = v[i, 0] * ux + v[i, 1] * uy
            v[i, 0] = v[i, 0] - along * ux + speeds[i] * ux
            v[i, 1] = v[i, 1] - along * uy + speeds[i] * uy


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
    d = np.ascontiguousarray(np.atleast_2d(np.asarray(directions, float)))
    n = len(d)
    o = np.ascontiguousarray(np.broadcast_to(np.asarray(origins, float), d.shape))
    c = np.asarray(centres, float)
    ranges, who, normal = np.full(n, np.inf), np.full(n, -1, np.int64), np.zeros((n, 3))
    if c.size == 0 or n == 0:
        return ranges, who, normal
    per_ray = c.ndim == 3
    if per_ray and c.shape[0] != n:
        raise ValueError(f"cast_people: people per ray {c.shape} for {n} rays")
    c = np.ascontiguousarray(c if per_ray else c[None])
    _cast_people(o, d, c, per_ray, float(radius), float(height), ranges, who, normal)
    return ranges, who, normal


@njit(cache=True)
def _cast_people(o, d, c, per_ray, radius, height, ranges, who, normal):
    r2 = radius * radius
    for i in range(d.shape[0]):
        people = c[i] if per_ray else c[0]
        dx, dy, dz = d[i, 0], d[i, 1], d[i, 2]
        oz = o[i, 2]
        a = dx * dx + dy * dy
        t_top = (height - oz) / dz if dz < 0 else math.inf
        best, best_k, best_top = math.inf, -1, False
        for k in range(people.shape[0]):
            ox, oy = o[i, 0] - people[k, 0], o[i, 1] - people[k, 1]
            cc = ox * ox + oy * oy - r2
            t = math.inf
            if cc > 0.0 and a > 1e-18:                # (from within a person's circle: none)
                b = ox * dx + oy * dy
                disc = b * b - a * cc
                if disc >= 0:
                    t_side = (-b - math.sqrt(disc)) / a
                    z = oz + t_side * dz
                    if t_side >= 0 and z >= 0.0 and z <= height:
                        t = t_side
            on_top = False
            if t_top > 0 and oz > height:             # the top disc, from above
                tx, ty = ox + t_top * dx, oy + t_top * dy
                if tx * tx + ty * ty <= r2 and t_top < t:
                    t, on_top = t_top, True
            if t < best:
                best, best_k, best_top = t, k, on_top
        if best_k < 0:
            continue
        ranges[i], who[i] = best, best_k
        if best_top:
            normal[i, 2] = 1.0
        else:
            px = o[i, 0] - people[best_k, 0] + best * dx
            py = o[i, 1] - people[best_k, 1] + best * dy
            norm = math.hypot(px, py)
            if norm > 0:
                normal[i, 0], normal[i, 1] = px / norm, py / norm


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
