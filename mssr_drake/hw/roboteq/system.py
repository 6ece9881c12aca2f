"""The Roboteq base in the diagram (docs/devices.md §3): :class:`RoboteqBase`, behind the
simulated base's ports — the command written, the wheel speeds from the encoder counts, the
counts checked before they are used."""

import math

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from mssr_drake.hw.device_system import declare_sample_age
from mssr_drake.hw.roboteq.driver import RoboteqDriver
from mssr_drake.hw.roboteq.protocol import counter_delta


class RoboteqBase(LeafSystem):
    """The drive base on a serial port, behind the same ports as the simulated base.

    .. pydrake_system::

        name: RoboteqBase
        input_ports:
        - wheel_speed_command
        output_ports:
        - wheel_speed_measured
        - age

    A publish event every ``period`` writes the command (rad/s → RPM) and asks for the
    encoder counts; an update event reads the answers and latches the wheel speeds from
    the last two counts, over the time between the queries they answer on the link's
    clock (the diagram's clock jitters against the device's in real time); ``age`` is
    how old they are [s]. A command that is not finite
    sends zero, and so does any command while the encoders have not answered for
    ``stale_timeout`` (their speeds then read zero: the odometry does not drift on).
    ``stop()`` sends zero at once (every way out calls it). The constructor runs the
    driver's start-up (``driver.start``): a controller whose channels are not in
    closed-loop speed mode is refused there, with the fix in the message, before the
    simulation starts and before any speed is sent.

    Counts are checked before they reach the output: outside the controller's 32 bits, or
    a change that would mean a wheel faster than ``max_wheel_speed`` [rad/s] (the base's
    limit with a margin) over the time between the queries, and the answer is dropped
    and counted in ``implausible`` (one corrupted digit, ``C=91020:1030``, read as
    3451 rad/s): the speeds hold, and the next good answer is measured from the last
    good one. After ``rebase_after`` such answers in a row the counts are taken as the
    new reference (the controller was reset), with no speed from the jump. The counters
    are signed 32-bit and wrap at ±2³¹: a change is taken the shorter way round
    (:func:`counter_delta`), so a wrap is a small step, not a jump.
    """

    def __init__(self, *, driver: RoboteqDriver, period: float = 0.02, watchdog_ms: int = 200,
                 stale_timeout: float = 0.5, max_wheel_speed: float = math.inf,
                 rebase_after: int = 5):
        LeafSystem.__init__(self)
        self.driver, self.period, self.stale_timeout = driver, period, stale_timeout
        self.max_wheel_speed, self.rebase_after = max_wheel_speed, rebase_after
        self.implausible = 0               # answers dropped, in all
        self._in_a_row = 0
        driver.start(watchdog_ms)            # a controller in another mode: refused here
        self._command = self.DeclareVectorInputPort("wheel_speed_command", 2)
        # speeds (2), time of the newest counts, their counts (2), their link time
        self._state = self.DeclareDiscreteState(np.array([0.0, 0.0, np.nan, 0.0, 0.0, np.nan]))
        self.DeclareVectorOutputPort(
            "wheel_speed_measured", BasicVector(2),
            lambda c, o: o.SetFromVector(c.get_discrete_state(self._state).value()[:2]),
            prerequisites_of_calc={self.discrete_state_ticket(self._state)})
        declare_sample_age(self, self._state, 2)
        self.DeclarePeriodicPublishEvent(period, 0.0, self._publish)
        self.DeclarePeriodicDiscreteUpdateEvent(period, period / 2, self._update)

    def _publish(self, context):
        command = np.asarray(self._command.Eval(context), float)
        t = context.get_discrete_state(self._state).value()[2]
        stale = np.isfinite(t) and context.get_time() - t > self.stale_timeout
        if not np.all(np.isfinite(command)) or stale:
            command = np.zeros(2)            # no encoder answers: do not drive blind
        self.driver.command(command[0], command[1])

    def _update(self, context, discrete_state):
        state = context.get_discrete_state(self._state).value().copy()
        fresh = self.driver.poll(context.get_time())
        if fresh is None:
            if np.isfinite(state[2]) and context.get_time() - state[2] > self.stale_timeout \
                    and (state[0] or state[1]):
                state[0] = state[1] = 0.0    # stale speeds are not integrated on
                discrete_state.get_mutable_vector(self._state).SetFromVector(state)
            return
        t, right, left, sampled = fresh
        if not np.isfinite(sampled):
            sampled = t                      # a link without a clock: the diagram's time
        if not all(-2**31 <= c < 2**31 for c in (right, left)):
            self._drop()                     # beyond the controller's 32-bit counters
            return
        if np.isfinite(state[5]) and sampled > state[5]:
            # the counters wrap at ±2³¹: the wheels moved by the shorter way round
            delta = counter_delta(right, state[3]), counter_delta(left, state[4])
            scale = 2 * math.pi / self.driver.cpr / (sampled - state[5])
            speeds = delta[0] * scale, delta[1] * scale
            if max(abs(speeds[0]), abs(speeds[1])) > self.max_wheel_speed:
                if self._drop():
                    return
                speeds = (0.0, 0.0)          # a new reference: no speed from the jump
            else:
                right, left = state[3] + delta[0], state[4] + delta[1]   # unwrapped
            state[0], state[1] = speeds
        self._in_a_row = 0
        state[2:6] = (t, right, left, sampled)
        discrete_state.get_mutable_vector(self._state).SetFromVector(state)

    def counters(self) -> dict:
        driver = self.driver
        return {"implausible": self.implausible, "refused": driver.refused,
                "bad_lines": driver.replies.errors, "startups": driver.startups,
                "echo_off": int(bool(driver.echo_off)),
                "wrong_mode": int(driver.mode_error is not None),
                "watchdog_confirmed": int(bool(driver.watchdog_confirmed))}

    def _drop(self) -> bool:
        """Counts one implausible answer; True while it is to be dropped (False: it has
        come ``rebase_after`` times in a row, and becomes the new reference)."""
        self.implausible += 1
        self._in_a_row += 1
        return self._in_a_row < self.rebase_after

    def stop(self) -> None:
        self.driver.stop()
