"""The Roboteq motor controller's ASCII command set (docs/devices.md): the codec, no I/O.

Lines end in ``\\r``. Commands ``!…`` are answered ``+`` (done) or ``-`` (refused);
queries such as ``?C`` (encoder counts) and ``?S`` (speeds, RPM) are answered
``C=a:b`` / ``S=a:b``; ``^RWD n`` sets the serial watchdog [ms], which stops the
motors when commands stop coming. Channel 1 is the right wheel, 2 the left.
"""

import collections
import math
import time

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from mssr_drake.errors import MssrError
from mssr_drake.hw.device_system import declare_sample_age
from mssr_drake.hw.lines import LineStream
from mssr_drake.hw.probe import DeviceProbe, ProbeSession


class RoboteqError(MssrError, ValueError):
    """A line that is not a Roboteq reply, or a command it cannot carry."""


def speed_command(rpm_right: int, rpm_left: int) -> bytes:
    """Both motors' speeds [RPM] in one line (``!S 1 r_!S 2 l``)."""
    for v in (rpm_right, rpm_left):
        if not -32768 <= int(v) <= 32767:
            raise RoboteqError(f"Roboteq: speed {v} RPM out of range")
    return f"!S 1 {int(rpm_right)}_!S 2 {int(rpm_left)}\r".encode()


def query(name: str) -> bytes:
    if name not in ("C", "S", "A", "V", "FF"):
        raise RoboteqError(f"Roboteq: no query ?{name} here")
    return f"?{name}\r".encode()


def watchdog_command(milliseconds: int) -> bytes:
    if not 0 <= milliseconds <= 65000:
        raise RoboteqError(f"Roboteq: watchdog {milliseconds} ms (0–65000)")
    return f"^RWD {int(milliseconds)}\r".encode()


def decode_reply(line: bytes):
    """``+``/``-`` -> True/False; ``C=a:b`` -> ("C", [a, b]); an echoed command -> None."""
    text = bytes(line).strip(b"\r\n ")
    try:
        text = text.decode("ascii")
    except UnicodeDecodeError:
        raise RoboteqError(f"Roboteq: {bytes(line)[:20]!r} is not ASCII") from None
    if text in ("+", "-"):
        return text == "+"
    if text[:1] in ("!", "?", "^", "~", "%"):
        return None                      # the controller echoes what it was sent
    name, sep, values = text.partition("=")
    if not sep or not name.isalpha():
        raise RoboteqError(f"Roboteq: {text[:30]!r} is not a reply")
    try:
        return name, [int(v) for v in values.split(":")]
    except ValueError:
        raise RoboteqError(f"Roboteq: {text[:30]!r}: not integers") from None


def encode_reply(name: str, values) -> bytes:
    return (f"{name}=" + ":".join(str(int(v)) for v in values) + "\r").encode()


class ReplyStream:
    """Replies from the controller's bytes; lines that are none are counted."""

    def __init__(self):
        self.lines = LineStream(terminator=b"\r", max_length=128)
        self.errors = 0

    def feed(self, data: bytes) -> list:
        out = []
        for line in self.lines.feed(data):
            if not line:
                continue
            try:
                reply = decode_reply(line)
            except RoboteqError:
                self.errors += 1
                continue
            if reply is not None:
                out.append(reply)
        return out


# --- the driver and the LeafSystem (host side)

class RoboteqDriver:
    """Wheel speeds to the controller, encoder counts back, over a SerialLink.

    ``counts_per_revolution``: encoder counts per wheel turn (after the gearing).
    ``configure(watchdog_ms)`` arms the controller's serial watchdog: with no command
    for that long, it stops the motors by itself.
    """

    def __init__(self, link, *, counts_per_revolution: int = 8192):
        self.link, self.cpr = link, counts_per_revolution
        self.replies = ReplyStream()
        self.counts = None                 # (time, right, left) of the latest ?C answer
        self.query_time = float("nan")     # the link clock's time of the latest ?C
        # The link clock's times of the ?C queries not answered yet, oldest first: each
        # answer is the counts at its own query (a late answer is not the latest query's).
        self.pending = collections.deque(maxlen=4)
        self.refused = 0
        self.watchdog_ms = None
        self._armed_at_failures = 0

    def configure(self, watchdog_ms: int) -> None:
        self.watchdog_ms = watchdog_ms
        self._armed_at_failures = getattr(self.link, "failures", 0)
        self.link.write(watchdog_command(watchdog_ms))

    def command(self, omega_R: float, omega_L: float) -> None:
        if self.watchdog_ms is not None and getattr(self.link, "failures", 0) \
                != self._armed_at_failures:
            self.configure(self.watchdog_ms)     # the port came back: arm the watchdog again
        rpm = [0 if not math.isfinite(w) else int(round(w * 60 / (2 * math.pi)))
               for w in (omega_R, omega_L)]
        self.link.write(speed_command(rpm[0], rpm[1]) + query("C"))
        self.query_time = self.link.write_time   # the controller counts when asked
        self.pending.append(self.query_time)

    def stop(self) -> None:
        self.link.write(speed_command(0, 0), force=True)

    def poll(self, now: float):
        """Reads what came; returns (now, right, left, sampled) if new counts arrived:
        ``sampled`` is the link clock's time of the query they answer — the oldest one not
        answered yet (answers come in the order asked, some late on a loaded machine)."""
        fresh = None
        for reply in self.replies.feed(self.link.read_available()):
            if reply is False:
                self.refused += 1
            elif isinstance(reply, tuple) and reply[0] == "C" and len(reply[1]) == 2:
                sampled = self.pending.popleft() if self.pending else self.query_time
                fresh = (now, reply[1][0], reply[1][1], sampled)
        if fresh is not None:
            self.counts = fresh
        return fresh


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
    ``stop()`` sends zero at once (every way out calls it).

    Counts are checked before they reach the output: outside the controller's 32 bits, or
    a change that would mean a wheel faster than ``max_wheel_speed`` [rad/s] (the base's
    limit with a margin) over the time between the queries, and the answer is dropped
    and counted in ``implausible`` (one corrupted digit, ``C=91020:1030``, read as
    3451 rad/s): the speeds hold, and the next good answer is measured from the last
    good one. After ``rebase_after`` such answers in a row the counts are taken as the
    new reference (the controller was reset), with no speed from the jump.
    """

    def __init__(self, *, driver: RoboteqDriver, period: float = 0.02, watchdog_ms: int = 200,
                 stale_timeout: float = 0.5, max_wheel_speed: float = math.inf,
                 rebase_after: int = 5):
        LeafSystem.__init__(self)
        self.driver, self.period, self.stale_timeout = driver, period, stale_timeout
        self.max_wheel_speed, self.rebase_after = max_wheel_speed, rebase_after
        self.implausible = 0               # answers dropped, in all
        self._in_a_row = 0
        driver.configure(watchdog_ms)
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
            scale = 2 * math.pi / self.driver.cpr / (sampled - state[5])
            speeds = (right - state[3]) * scale, (left - state[4]) * scale
            if max(abs(speeds[0]), abs(speeds[1])) > self.max_wheel_speed:
                if self._drop():
                    return
                speeds = (0.0, 0.0)          # a new reference: no speed from the jump
            state[0], state[1] = speeds
        self._in_a_row = 0
        state[2:6] = (t, right, left, sampled)
        discrete_state.get_mutable_vector(self._state).SetFromVector(state)

    def counters(self) -> dict:
        return {"implausible": self.implausible, "refused": self.driver.refused,
                "bad_lines": self.driver.replies.errors}

    def _drop(self) -> bool:
        """Counts one implausible answer; True while it is to be dropped (False: it has
        come ``rebase_after`` times in a row, and becomes the new reference)."""
        self.implausible += 1
        self._in_a_row += 1
        return self._in_a_row < self.rebase_after

    def stop(self) -> None:
        self.driver.stop()


# --- mssr hw probe

def _probe(link, now) -> ProbeSession:
    driver = RoboteqDriver(link)

    def poll():
        driver.command(0.0, 0.0)           # a probe never moves the robot
        time.sleep(0.02)
        fresh = driver.poll(now())
        return [{"t": fresh[0], "counts_right": fresh[1], "counts_left": fresh[2]}] \
            if fresh else []

    return ProbeSession(poll=poll, summary=lambda: {"refused": driver.refused})


PROBE = DeviceProbe("base", baud=lambda hw: hw.base_baud, open=_probe)
