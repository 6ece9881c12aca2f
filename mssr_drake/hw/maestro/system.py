"""The Maestro in the diagram (docs/devices.md §2): :class:`MaestroTilt`, the laser's tilt
mount commanded by pitch, its position read back."""

import math

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from mssr_drake.hw.device_system import declare_sample_age
from mssr_drake.hw.maestro.driver import MaestroDriver


class MaestroTilt(LeafSystem):
    """The laser's tilt mount on a Maestro: commanded by pitch, its position read back.

    .. pydrake_system::

        name: MaestroTilt
        input_ports:
        - pitch_command
        output_ports:
        - pitch
        - age

    A publish event every ``period`` sets the target and asks for the position and the
    error register; an update latches the position's pitch [rad]; ``age`` is how old it is
    [s]. A pitch outside the servo's calibrated range is clamped to it (and counted).
    """

    def __init__(self, *, driver: MaestroDriver, period: float = 0.02):
        LeafSystem.__init__(self)
        self.driver = driver
        self._command = self.DeclareVectorInputPort("pitch_command", 1)
        self._state = self.DeclareDiscreteState(np.array([np.nan, np.nan]))   # pitch, time
        self.DeclareVectorOutputPort(
            "pitch", BasicVector(1),
            lambda c, o: o.SetAtIndex(0, c.get_discrete_state(self._state).value()[0]),
            prerequisites_of_calc={self.discrete_state_ticket(self._state)})
        declare_sample_age(self, self._state, 1)
        self.DeclarePeriodicPublishEvent(period, 0.0, self._publish)
        self.DeclarePeriodicDiscreteUpdateEvent(period, period / 2, self._update)

    def counters(self) -> dict:
        """``implausible`` (positions outside the calibrated range, error registers with
        bits no Maestro sets), ``clamped``, ``off`` (positions of 0), ``unanswered``,
        ``device_errors`` (the Maestro's error bits by name, each time it reported them) and
        ``errors_at_start`` (the register the start-up read and cleared)."""
        return self.driver.counters()

    def _publish(self, context):
        pitch = float(self._command.Eval(context)[0])
        if math.isfinite(pitch):
            self.driver.command_pitch(pitch)

    def _update(self, context, discrete_state):
        pitch = self.driver.poll()
        if pitch is not None:
            discrete_state.get_mutable_vector(self._state).SetFromVector(
                [pitch, context.get_time()])
