"""The Roboteq motor controller's ASCII command set (docs/devices.md §3):
the codec (no I/O), the driver, and the base LeafSystem.

Lines end in ``\\r`` (``_`` counts as one). Commands ``!…`` are answered ``+`` (done) or
``-`` (refused); queries such as ``?C`` (encoder counts) and ``?S`` (speeds, RPM) are
answered ``C=a:b`` / ``S=a:b`` (``?C 2``: ``C=b``); ``^RWD n`` sets the serial watchdog
[ms], which stops the motors when commands stop coming. From power-on the controller
echoes every character it takes (``^ECHOF 1`` stops it); the codec reads its lines echo
on or off. Channel 1 is the right wheel, 2 the left.
"""

import collections
import math
import time

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from mssr_drake.errors import MssrError
from mssr_drake.hw.device_system import declare_sample_age
from mssr_drake.hw.lines import LineStream
from mssr_drake.hw.link import ReplyWait
from mssr_drake.hw.probe import DeviceProbe, ProbeSession


class RoboteqError(MssrError, ValueError):
    """A line that is not a Roboteq reply, or a command it cannot carry, or a controller
    set up for another operating mode than the driver needs."""


SPEED_LIMIT_RPM = 32767        # [RQ V1.8 "S"]: signed 16-bit; V2.1 allows ±65535, V1.8 limits
WATCHDOG_MAX_MS = 65000        # [RQ "RWD"]: 0 (off) … 65000 ms
CLOSED_LOOP_SPEED = 1          # [RQ "MMOD"]: 1 = closed-loop speed (ROS drivers: ^MMOD 1)
PREFIXES = "!?^~%#"            # [RQ; RQ-py]: runtime, query, set, read, maintenance, history
TEXT_ANSWERS = ("FID", "$1E", "TRN")   # answers whose value is text [RQ "FID"; RQ-api]
_INT32 = 2**32
#: How long the start-up waits for its answers (the modes) [s]: a controller answers a
#: query within milliseconds [RQ "Communication Protocol Description"]; one that is off
#: is started again when it answers.
STARTUP_TIMEOUT_S = 0.5


class Echo(str):
    """A segment of a line that is the controller's echo of a command (echo on)."""


def speed_command(rpm_right: int, rpm_left: int) -> bytes:
    """Both motors' speeds [RPM] in one line (``!S 1 r_!S 2 l``)."""
    for v in (rpm_right, rpm_left):
        if not -SPEED_LIMIT_RPM - 1 <= int(v) <= SPEED_LIMIT_RPM:
            raise RoboteqError(f"Roboteq: speed {v} RPM out of range")
    return f"!S 1 {int(rpm_right)}_!S 2 {int(rpm_left)}\r".encode()


def query(name: str, channel: int | None = None) -> bytes:
    """``?C`` (all channels) or ``?C 2`` (one) [RQ V2.1 "Runtime Queries"]."""
    if name not in ("C", "S", "A", "V", "FF", "FID"):
        raise RoboteqError(f"Roboteq: no query ?{name} here")
    if channel is None:
        return f"?{name}\r".encode()
    if name in ("FF", "FID") or not 1 <= int(channel) <= (3 if name == "V" else 2):
        raise RoboteqError(f"Roboteq: ?{name} has no channel {channel}")
    return f"?{name} {int(channel)}\r".encode()


def watchdog_command(milliseconds: int) -> bytes:
    if not 0 <= milliseconds <= WATCHDOG_MAX_MS:
        raise RoboteqError(f"Roboteq: watchdog {milliseconds} ms (0–{WATCHDOG_MAX_MS})")
    return f"^RWD {int(milliseconds)}\r".encode()


def echo_command(on: bool) -> bytes:
    """``^ECHOF 1`` turns the echo off, ``^ECHOF 0`` on [RQ V2.0 "ECHOF", HexCode 09]."""
    return b"^ECHOF 0\r" if on else b"^ECHOF 1\r"


# The start-up, one write: echo off, both motors to zero in every mode the driver may meet
# (open loop: 0 power; closed-loop speed: 0 RPM), the watchdog, then read back the watchdog,
# the operating modes and the firmware id. What each line expects back, in this order:
STARTUP_REPLIES = ("+", "+", "+", "+", "RWD", "MMOD", "FID")


def startup_lines(watchdog_ms: int) -> bytes:
    return (echo_command(False) + b"!G 1 0_!G 2 0\r" + watchdog_command(watchdog_ms)
            + b"~RWD\r~MMOD\r" + query("FID"))


def counter_delta(counts: int, before: int) -> int:
    """How far a signed 32-bit counter moved from ``before`` to ``counts``, across a wrap
    at ±2³¹ [RQ "C"] (``before`` may be unwrapped: only its value mod 2³² matters)."""
    return (int(counts) - int(before) + 2**31) % _INT32 - 2**31


def decode_reply(line: bytes):
    """One reply: ``+``/``-`` -> True/False; ``C=a:b`` -> ("C", [a, b]); ``FID=text`` ->
    ("FID", "text"); an echoed command -> None."""
    text = bytes(line).strip(b"\r\n ")
    try:
        text = text.decode("ascii")
    except UnicodeDecodeError:
        raise RoboteqError(f"Roboteq: {bytes(line)[:20]!r} is not ASCII") from None
    if text in ("+", "-"):
        return text == "+"
    if text[:1] in PREFIXES:
        return None                      # the controller echoes what it was sent
    name, sep, values = text.partition("=")
    if not sep or not name or not (name.isalpha() or name[:1] == "$" and name[1:].isalnum()):
        raise RoboteqError(f"Roboteq: {text[:30]!r} is not a reply")
    if name.upper() in TEXT_ANSWERS:
        return name.upper(), values
    try:
        return name.upper(), [int(v) for v in values.split(":")]
    except ValueError:
        raise RoboteqError(f"Roboteq: {text[:30]!r}: not integers") from None


def decode_segment(segment: str) -> list:
    """The replies and echoes in one ``_``-separated piece of a line. A ``+`` / ``-`` may
    share it with an echo: before it (the controller sent no CR after it) or after it
    (the echo stopped at the error); our commands never begin or end with either."""
    segment = segment.strip(" ")
    head = []
    while segment[:1] in ("+", "-") and (len(segment) == 1 or segment[1] in "+-" + PREFIXES):
        head.append(segment[0] == "+")
        segment = segment[1:].lstrip(" ")
    if not segment:
        return head
    if segment[0] in PREFIXES:
        tail = []
        while segment[-1:] in ("+", "-"):
            tail.insert(0, segment[-1] == "+")
            segment = segment[:-1].rstrip(" ")
        return head + [Echo(segment)] + tail
    return head + [decode_reply(segment.encode("ascii"))]


def decode_line(line: bytes) -> tuple[list, int]:
    """Everything in one CR-terminated line, echo on or off: (items, bad pieces), each item
    True / False / (name, values) / :class:`Echo`. ``_`` parts a line the way it parts
    commands: the echo of ``?C_`` runs on into its answer, ``?C_C=1:2``."""
    try:
        text = bytes(line).decode("ascii")
    except UnicodeDecodeError:
        return [], 1
    items, bad = [], 0
    for segment in text.split("_"):
        try:
            items += decode_segment(segment)
        except RoboteqError:
            bad += 1
    return items, bad


def encode_reply(name: str, values) -> bytes:
    return (f"{name}=" + ":".join(str(int(v)) for v in values) + "\r").encode()


class ReplyStream:
    """Replies from the controller's bytes, echo on or off; pieces that are none are
    counted (``errors``), echoes too (``echoes``), and 0x06 present-check answers
    (``present``) [RQ "Controller Present Check"]."""

    def __init__(self):
        self.lines = LineStream(terminator=b"\r", max_length=128)
        self.errors = 0
        self.echoes = 0
        self.present = 0

    def items(self, data: bytes) -> list:
        """Replies and :class:`Echo` pieces, in the order they came."""
        data = bytes(data)
        if b"\x06" in data or b"\n" in data:
            self.present += data.count(b"\x06")
            data = data.replace(b"\x06", b"").replace(b"\n", b"")
        out = []
        for line in self.lines.feed(data):
            items, bad = decode_line(line)
            self.errors += bad
            for item in items:
                if isinstance(item, Echo):
                    self.echoes += 1
                if item is not None:
                    out.append(item)
        return out

    def feed(self, data: bytes) -> list:
        """The replies only: True / False / (name, values)."""
        return [item for item in self.items(data) if not isinstance(item, Echo)]


# --- the driver and the LeafSystem (host side)

class RoboteqDriver:
    """Wheel speeds to the controller, encoder counts back, over a SerialLink.

    ``counts_per_revolution``: encoder counts per wheel turn (after the gearing).
    ``configure(watchdog_ms)`` sends the start-up (:func:`startup_lines`): echo off, both
    motors to zero, the serial watchdog armed (with no command for that long, the
    controller stops the motors by itself), and reads back the watchdog, the operating
    modes and the firmware id. It works from the controller's power-on state (echo on)
    and from any a previous process left: the answers are read echo on or off.

    Whether the echo went off is read from the answers, not from ``+`` (which line a
    bare ``+`` answers is lost with any lost line): the ``~RWD`` after ``^ECHOF 1`` comes
    back without its echo. The start-up is sent again at the next command when the link
    failed and came back (what it had buffered is dropped first), and — at most every
    ``resend_after`` commands, ``startup_attempts`` times in a row — when the controller
    kept its echo on, read back another watchdog than set, or echoes again after its
    echo went off (it was reset or power-cycled: its watchdog is back at 1000 ms).

    ``start(watchdog_ms)`` is ``configure`` and then the wait for the modes read back
    (on the link's clock, so that a replay reads as often as the run did): a channel
    that is not in closed-loop speed mode raises :class:`RoboteqError` there, before any
    speed is sent (``!S`` asks for RPM, which only that mode runs). An answer that only
    comes later (the controller was off at start-up) is never raised mid-run: the
    driver keeps it in ``mode_error`` and sends zero speeds from then on.

    Each command and query expects one answer, in the order sent; an answer is matched
    to the oldest expectation it fits (the ones before it were lost), and ``-`` to the
    oldest one: a ``?C`` answer carries the link clock's time of its own query.
    """

    def __init__(self, link, *, counts_per_revolution: int = 8192, resend_after: int = 50,
                 startup_attempts: int = 3):
        self.link, self.cpr = link, counts_per_revolution
        self.resend_after, self.startup_attempts = resend_after, startup_attempts
        self.replies = ReplyStream()
        self.counts = None                 # (time, right, left, sampled) of the latest ?C
        self.query_time = float("nan")     # the link clock's time of the latest ?C
        # What each line sent expects back, oldest first: (kind, link time); kind "+" for
        # a command, the answer's name for a query.
        self.expected = collections.deque(maxlen=64)
        self.refused = 0
        self.watchdog_ms = None
        self.echo_off = None               # True: the start-up's ~RWD came back unechoed
        self.watchdog_confirmed = False
        self.modes = None                  # the channels' operating modes, as read back
        self.mode_error = None             # why the modes read back cannot run !S (or None)
        self.firmware = None
        self.startups = 0                  # start-ups sent, in all
        self._attempts = 0                 # start-ups in a row not confirmed
        self._need_startup = False
        self._since_startup = 0
        self._startup_echoed = False
        self._answered = False             # the start-up's ~RWD was answered
        self._heard = False                # bytes came since the start-up
        self._armed_at_failures = 0

    def configure(self, watchdog_ms: int) -> None:
        lines = startup_lines(watchdog_ms)
        self.watchdog_ms = watchdog_ms
        self._armed_at_failures = getattr(self.link, "failures", 0)
        self.startups += 1
        self._attempts += 1
        self._need_startup, self._since_startup = False, 0
        self.echo_off, self.watchdog_confirmed, self._startup_echoed = None, False, False
        self._answered = self._heard = False
        self.link.write(lines)
        self.expected.extend((kind, self.link.write_time) for kind in STARTUP_REPLIES)

    def start(self, watchdog_ms: int, timeout: float = STARTUP_TIMEOUT_S) -> None:
        """The start-up (:meth:`configure`), then its answers read until the operating
        modes come back or ``timeout`` [s] passes on the link's clock (a controller that
        is off answers later: the start-up is sent again then). Raises
        :class:`RoboteqError` when a channel is not in closed-loop speed mode — before
        the first speed command."""
        self.configure(watchdog_ms)
        wait = ReplyWait(self.link, timeout)
        while self.modes is None:
            self.poll(math.nan, wait=0.01)
            if wait.over():
                break
        if self.mode_error is not None:
            raise RoboteqError(self.mode_error)

    def _want_startup(self) -> None:
        if self._attempts < self.startup_attempts:
            self._need_startup = True

    def _startup_due(self) -> bool:
        """Whether to send the start-up again now: asked for, or its ``~RWD`` never
        answered — lost while the link or the controller was down (then without end: the
        controller may come back) or refused (then ``startup_attempts`` times)."""
        if self._since_startup < self.resend_after:
            return False
        return self._need_startup or not self._answered and (
            not self._heard or self._attempts < self.startup_attempts)

    def command(self, omega_R: float, omega_L: float) -> None:
        if self.watchdog_ms is not None:
            if getattr(self.link, "failures", 0) != self._armed_at_failures:
                # the port came back: what was in flight is gone; start up again
                reset_input = getattr(self.link, "reset_input", None)
                if reset_input is not None:
                    reset_input()
                self.expected.clear()
                self._attempts = 0
                self.configure(self.watchdog_ms)
            elif self._startup_due():
                self.configure(self.watchdog_ms)
        self._since_startup += 1
        if self.mode_error is not None:
            omega_R = omega_L = 0.0          # a channel in another mode: never driven
        rpm = [0 if not math.isfinite(w) else int(round(w * 60 / (2 * math.pi)))
               for w in (omega_R, omega_L)]
        self.link.write(speed_command(rpm[0], rpm[1]) + query("C"))
        self.query_time = self.link.write_time   # the controller counts when asked
        self.expected.extend([("+", self.query_time), ("+", self.query_time),
                              ("C", self.query_time)])

    def identify(self) -> None:
        """Asks for the firmware id (``?FID``); ``firmware`` holds it once answered."""
        self.link.write(query("FID"))
        self.expected.append(("FID", self.link.write_time))

    def stop(self) -> None:
        self.link.write(speed_command(0, 0), force=True)
        self.expected.extend([("+", self.link.write_time)] * 2)

    def _match(self, reply):
        """The expectation ``reply`` answers (popped with the lost ones before it), or None."""
        if reply is False:
            return self.expected.popleft() if self.expected else None
        kind = "+" if reply is True else {"$08": "RWD", "$1E": "FID"}.get(reply[0], reply[0])
        for i, entry in enumerate(self.expected):
            if entry[0] == kind:
                for _ in range(i):
                    self.expected.popleft()
                return self.expected.popleft()
        return None                          # not asked for (a previous process's)

    def _echo(self, text: str) -> None:
        if text.upper().startswith("~RWD"):
            self._startup_echoed = True          # the start-up's echo did not go off
        elif self.echo_off:
            # echoing again after it went off: reset behind our back; what was in
            # flight was lost with it
            self.echo_off = None
            self.expected.clear()
            self._want_startup()

    def _answer(self, name: str, values) -> None:
        if name in ("RWD", "$08") and isinstance(values, list):
            self._answered = True
            self.watchdog_confirmed = values == [self.watchdog_ms]
            self.echo_off = not self._startup_echoed
            if self.watchdog_confirmed and self.echo_off:
                self._attempts = 0               # the start-up took
            else:
                self._want_startup()
        elif name == "MMOD" and isinstance(values, list):
            self.modes = values
            self.mode_error = None if all(m == CLOSED_LOOP_SPEED for m in values) else (
                f"Roboteq: the controller runs its channels in operating modes "
                f"{':'.join(map(str, values))} (MMOD); mssr-drake sends speeds in "
                f"RPM (!S), which needs closed-loop speed on both: ^MMOD 1 1, ^MMOD 2 1, "
                f"then %EESAV to keep it")
        elif name in ("FID", "$1E") and isinstance(values, str):
            self.firmware = values

    def poll(self, now: float, wait: float = 0.0):
        """Reads what came (waiting up to ``wait`` [s] for it); returns (now, right, left,
        sampled) if new counts arrived: ``sampled`` is the link clock's time of the query
        they answer (answers come in the order asked, some late on a loaded machine)."""
        fresh = None
        data = self.link.read_available(wait) if wait else self.link.read_available()
        self._heard = self._heard or bool(data)
        for reply in self.replies.items(data):
            if isinstance(reply, Echo):
                self._echo(reply)
                continue
            entry = self._match(reply)
            if reply is False:
                self.refused += 1
            elif isinstance(reply, tuple):
                name, values = reply
                if name == "C" and isinstance(values, list) and len(values) == 2:
                    sampled = entry[1] if entry is not None else self.query_time
                    fresh = (now, values[0], values[1], sampled)
                else:
                    self._answer(name, values)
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


# --- mssr hw probe

def _probe(link, now) -> ProbeSession:
    driver = RoboteqDriver(link)           # no start-up: the controller is left as it is
    driver.identify()

    def poll():
        driver.command(0.0, 0.0)           # a probe never moves the robot
        time.sleep(0.02)
        fresh = driver.poll(now())
        return [{"t": fresh[0], "counts_right": fresh[1], "counts_left": fresh[2]}] \
            if fresh else []

    return ProbeSession(poll=poll, summary=lambda: {"refused": driver.refused,
                                                    "firmware": driver.firmware})


PROBE = DeviceProbe("base", baud=lambda hw: hw.base_baud, open=_probe)
