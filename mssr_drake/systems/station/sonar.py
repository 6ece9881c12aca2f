"""The simulated ultrasonic ring (§4, fig. 7): SRF08-like rangers at the front and both sides.

The rangers fire one after another; each ranging casts its beam's cone against the
world (:mod:`mssr_drake.systems.station.sonar_math`).
"""

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from mssr_drake.scenario import SonarParams
from mssr_drake.systems.ports import eval_optional
from mssr_drake.systems.station.people import PeopleInput
from mssr_drake.systems.station.people_math import cast_people
from mssr_drake.systems.station.sonar_math import (
    cone_directions,
    obstacles_for_sonar,
    ranger_rays_W,
    sonar_range,
)
from mssr_drake.world import WorldError


class SonarRing(LeafSystem):
    """The ultrasonic rangers, fired one after another (SRF08s share their echoes' air).

    .. pydrake_system::

        name: SonarRing
        input_ports:
        - base_pose
        - uniform (optional)
        - noise (optional)
        - people (optional)
        output_ports:
        - ranges
        - times

    - ``base_pose``: the true (x, y, θ) of the robot's base.
    - ``uniform``: uniform [0, 1) samples, one per ray of a beam, and ``noise``:
      one standard normal, both from ``RandomSource``s at the ranging period.
    - ``people``: the people walking in the world (:class:`~.people.Walkers`' output), when
      ``people`` (their PeopleParams and number) is given: each ping meets them too.
    - ``ranges``: each ranger's last first-echo range [m], NaN for no echo (in
      the order of ``names``); ``times``: when each was measured [s] (NaN
      before its first).

    Every ``ranging_period`` one ranger completes a ranging, in turn.
    """

    def __init__(self, *, world, sonars: dict, params: SonarParams, people=None):
        LeafSystem.__init__(self)
        if not sonars:
            raise WorldError("SonarRing: the robot has no sonar_* frames")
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
        self._people = PeopleInput(self, people)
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
        return ranger_rays_W(pose, self.positions[k], self.yaws[k], self.directions_S)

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
        seen, walkers = None, self._people.states(context)
        if walkers is not None:
            size = self._people.size
            r, _, normal = cast_people(origin, directions, walkers[:, :2], size.radius,
                                       size.height)
            seen = (r, normal)
        state[k] = sonar_range(self.prims, origin, directions, self.params, uniform, noise,
                               people=seen)
        state[n + k] = context.get_time()
        state[2 * n] = (k + 1) % n
        discrete_state.get_mutable_vector(self._state).SetFromVector(state)
