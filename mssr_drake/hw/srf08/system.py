"""The SRF08 ring in the diagram (docs/devices.md §5): :class:`Srf08Ring`, behind the
simulated ring's ports — a ranger fired and the previous one read every ranging period,
ranges beyond reach counted, not used."""

import math

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from mssr_drake.hw.srf08.driver import Srf08RingDriver
from mssr_drake.hw.srf08.protocol import MAX_RANGE_M


class Srf08Ring(LeafSystem):
    """The ultrasonic ring on its adapter, behind the simulated ring's ports.

    .. pydrake_system::

        name: Srf08Ring
        output_ports:
        - ranges
        - times
        - age

    Every ``ranging_period`` (65 ms: the SRF08's) the next ranger is fired and the
    previous one read: ``ranges`` [m] (NaN: no echo) and ``times`` (when each was
    read) in the order of ``addresses``, as :class:`~mssr_drake.systems.station.sonar.SonarRing`;
    ``age`` [s], how old the newest of them is (inf before the first), as every device's.
    At construction it asks the driver for its start-up (``startup=False``: not): the
    rangers' gain and range register are set and their revisions read (``revisions`` in
    :meth:`counters`). A range beyond the driver's ``max_range_m`` (:data:`MAX_RANGE_M` at
    the power-up range register) is no reading: that ranger keeps its last one, and it is
    counted in ``implausible``; a ranger read while still ranging, in ``busy``. A ranger
    that does not acknowledge its start (the adapter's 0x00: nothing at that address)
    reads NaN from then on until it answers, and its unacknowledged starts are counted in
    ``missing`` (by address).
    """

    def __init__(self, *, driver: Srf08RingDriver, ranging_period: float = 0.065,
                 startup: bool = True):
        LeafSystem.__init__(self)
        self.driver = driver
        if startup and hasattr(driver, "request_startup"):   # (a scripted driver has none)
            driver.request_startup()
        self.implausible = 0
        n = len(driver.addresses)
        self._state = self.DeclareDiscreteState(np.full(2 * n, np.nan))
        ticket = {self.discrete_state_ticket(self._state)}
        self.DeclareVectorOutputPort("ranges", BasicVector(n), lambda c, o: o.SetFromVector(
            c.get_discrete_state(self._state).value()[:n]), prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("times", BasicVector(n), lambda c, o: o.SetFromVector(
            c.get_discrete_state(self._state).value()[n:]), prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("age", BasicVector(1), self._calc_age,
                                     prerequisites_of_calc={*ticket, self.time_ticket()})
        self.DeclarePeriodicPublishEvent(ranging_period, 0.0, lambda c: self.driver.step())
        self.DeclarePeriodicDiscreteUpdateEvent(ranging_period, ranging_period / 2,
                                                self._update)

    def _calc_age(self, context, out):
        n = len(self.driver.addresses)
        times = context.get_discrete_state(self._state).value()[n:]
        read = times[np.isfinite(times)]
        out.SetAtIndex(0, context.get_time() - read.max() if read.size else math.inf)

    def counters(self) -> dict:
        d = self.driver
        return {"implausible": self.implausible, "waited": d.waited, "timeouts": d.timeouts,
                "busy": getattr(d, "busy", 0), "startups": getattr(d, "startups", 0),
                "echoes": getattr(d, "echoes", 0),
                "revisions": {f"0x{a:02X}": r for a, r in zip(d.addresses,
                                                               getattr(d, "revisions", []))},
                "missing": {f"0x{a:02X}": n for a, n in zip(self.driver.addresses,
                                                             self.driver.unanswered) if n}}

    def _update(self, context, discrete_state):
        n = len(self.driver.addresses)
        state = context.get_discrete_state(self._state).value().copy()
        for k, r in self.driver.poll():
            if r is None:                    # no ranger there: no range, and no stale one
                state[k] = np.nan
                continue
            if r > getattr(self.driver, "max_range_m", MAX_RANGE_M):
                self.implausible += 1
                continue
            state[k], state[n + k] = r, context.get_time()
        discrete_state.get_mutable_vector(self._state).SetFromVector(state)
