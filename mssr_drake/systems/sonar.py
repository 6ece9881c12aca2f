"""The ultrasonic ring (§4, fig. 7): SRF08-like rangers at the front and both sides.

Each ranger's beam is a cone, cast as a grid of rays against the world; the
first echo is the nearest ray that returns one. A ray that meets a surface more
obliquely than the critical incidence reflects the ping away and returns an
echo only by chance, so an oblique wall can be missed, as real sonar does.
The ground is not ranged (a ranger is mounted and gain-limited not to see it).
"""

import math

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from mssr_drake.raycast import HALFSPACE, Primitives, cast_rays, surface_normal
from mssr_drake.scenario import SonarParams
from mssr_drake.systems.ports import eval_optional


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
                noise: float = 0.0) -> float:
    """One ranging: the nearest echo [m] (whole resolution steps, at least min_range), or
    NaN when no ray within max_range returns one. ``uniform`` (k,) in [0, 1) decides the
    oblique rays' echoes; ``noise`` [m] is added before rounding."""
    ranges, hit = cast_rays(prims, origin_W, directions_W, max_range=params.max_range)
    found = np.flatnonzero(np.isfinite(ranges) & (hit >= 0))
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
        n = surface_normal(prims, int(hit[k]), [o[i] + r_k * d[i] for i in range(3)])
        if abs(n[0] * d[0] + n[1] * d[1] + n[2] * d[2]) >= critical \
                or uniform[k] < params.oblique_echo_probability:
            r = max(params.min_range, round((r_k + float(noise)) / params.resolution)
                    * params.resolution)
            return r if r <= params.max_range else math.nan
    return math.nan


class SonarRing(LeafSystem):
    """The ultrasonic rangers, fired one after another (SRF08s share their echoes' air).

    .. pydrake_system::

        name: SonarRing
        input_ports:
        - base_pose
        - uniform (optional)
        - noise (optional)
        output_ports:
        - ranges
        - times

    - ``base_pose``: the true (x, y, θ) of the robot's base.
    - ``uniform``: uniform [0, 1) samples, one per ray of a beam, and ``noise``:
      one standard normal, both from ``RandomSource``s at the ranging period.
    - ``ranges``: each ranger's last first-echo range [m], NaN for no echo (in
      the order of ``names``); ``times``: when each was measured [s] (NaN
      before its first).

    Every ``ranging_period`` one ranger completes a ranging, in turn.
    """

    def __init__(self, *, world, sonars: dict, params: SonarParams):
        LeafSystem.__init__(self)
        if not sonars:
            raise ValueError("SonarRing: the robot has no sonar_* frames")
        self.params = params
        self.names = list(sonars)
        self.positions = np.array([sonars[n][0] for n in self.names], float)
        self.yaws = np.array([sonars[n][1] for n in self.names], float)
        self.prims = obstacles_for_sonar(world.primitives)
        self.directions_S = cone_directions(params)
        n = len(self.names)
        self._pose = self.DeclareVectorInputPort("base_pose", 3)
        self._uniform = self.DeclareVectorInputPort("uniform", len(self.directions_S))
        self._noise = self.DeclareVectorInputPort("noise", 1)
        # ranges (n), times (n), the next ranger to fire
        self._state = self.DeclareDiscreteState(np.concatenate([np.full(2 * n, np.nan), [0.0]]))
        ticket = {self.discrete_state_ticket(self._state)}
        self.DeclareVectorOutputPort(
            "ranges", BasicVector(n),
            lambda c, o: o.SetFromVector(c.get_discrete_state(self._state).value()[:n]),
            prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort(
            "times", BasicVector(n),
            lambda c, o: o.SetFromVector(c.get_discrete_state(self._state).value()[n:2 * n]),
            prerequisites_of_calc=ticket)
        self.DeclarePeriodicDiscreteUpdateEvent(params.ranging_period, params.ranging_period,
                                                self._update)

    def sensor_rays_W(self, pose, k: int):
        """(origin (3,), directions (m, 3)) of ranger ``k`` in the world at base ``pose``."""
        c, s = math.cos(pose[2]), math.sin(pose[2])
        p = self.positions[k]
        origin = np.array([pose[0] + c * p[0] - s * p[1], pose[1] + s * p[0] + c * p[1], p[2]])
        yaw = pose[2] + self.yaws[k]
        cy, sy = math.cos(yaw), math.sin(yaw)
        d = self.directions_S
        directions = np.column_stack([cy * d[:, 0] - sy * d[:, 1], sy * d[:, 0] + cy * d[:, 1],
                                      d[:, 2]])
        return origin, directions

    def _update(self, context, discrete_state):
        n = len(self.names)
        state = context.get_discrete_state(self._state).value().copy()
        k = int(state[2 * n]) % n
        pose = np.asarray(self._pose.Eval(context))
        origin, directions = self.sensor_rays_W(pose, k)
        uniform = eval_optional(self._uniform, context)
        uniform = np.ones(len(directions)) if uniform is None else np.asarray(uniform)
        noise = eval_optional(self._noise, context)
        noise = 0.0 if noise is None else self.params.noise_std * float(noise[0])
        state[k] = sonar_range(self.prims, origin, directions, self.params, uniform, noise)
        state[n + k] = context.get_time()
        state[2 * n] = (k + 1) % n
        discrete_state.get_mutable_vector(self._state).SetFromVector(state)
