"""What the device LeafSystems share: a latched reading and how old it is."""

import math

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import BasicVector, LeafSystem

from mssr_drake.messages import Measurement


class MeasurementDevice(LeafSystem):
    """Polls a device every ``period`` and latches its newest reading as a ``Measurement``
    on the output ``name``, with an ``age`` output [s] (inf before the first reading).
    Subclasses implement ``read(context)`` -> (values (k, m), ids (k,)) or None."""

    def __init__(self, *, name: str, period: float):
        LeafSystem.__init__(self)
        self._state = self.DeclareAbstractState(Value(Measurement()))
        self.DeclareStateOutputPort(name, self._state)
        self.DeclareVectorOutputPort("age", BasicVector(1), self._calc_age,
                                     prerequisites_of_calc={
                                         self.abstract_state_ticket(self._state),
                                         self.time_ticket()})
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._update)

    def _get(self, context) -> Measurement:
        return context.get_abstract_state(int(self._state)).get_value()

    def _calc_age(self, context, out):
        m = self._get(context)
        out.SetAtIndex(0, context.get_time() - m.time if m.seq >= 0 else math.inf)

    def read(self, context):
        raise NotImplementedError

    def _update(self, context, state):
        reading = self.read(context)
        if reading is None:
            return
        values, ids = reading
        old = self._get(context)
        state.get_mutable_abstract_state(int(self._state)).set_value(Measurement(
            seq=old.seq + 1, time=context.get_time(), values=np.asarray(values, float),
            ids=np.asarray(ids, np.int64)))


def declare_sample_age(system: LeafSystem, state_index, time_slot: int) -> None:
    """An ``age`` output [s] from the time a discrete state holds in ``time_slot`` (NaN:
    nothing yet, inf)."""

    def calc(context, out):
        t = context.get_discrete_state(state_index).value()[time_slot]
        out.SetAtIndex(0, context.get_time() - t if np.isfinite(t) else np.inf)

    system.DeclareVectorOutputPort("age", BasicVector(1), calc, prerequisites_of_calc={
        system.discrete_state_ticket(state_index), system.time_ticket()})
