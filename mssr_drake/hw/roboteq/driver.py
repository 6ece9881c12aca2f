"""The Roboteq driver (docs/devices.md §3): wheel speeds to the controller and encoder
counts back over a serial link — the start-up that arms the serial watchdog and reads the
operating modes, each answer matched to what asked for it on the link's clock — and the
``PROBE`` that ``mssr hw probe`` reads it by.
"""

import collections
import math
import time

from mssr_drake.hw.link import ReplyWait
from mssr_drake.hw.probe import DeviceProbe, ProbeSession
from mssr_drake.hw.roboteq.protocol import (
    CLOSED_LOOP_SPEED,
    Echo,
    ReplyStream,
    RoboteqError,
    echo_command,
    query,
    speed_command,
    watchdog_command,
)

#: How long the start-up waits for its answers (the modes) [s]: a controller answers a
#: query within milliseconds [RQ "Communication Protocol Description"]; one that is off
#: is started again when it answers.
STARTUP_TIMEOUT_S = 0.5


# The start-up, one write: echo off, both motors to zero in every mode the driver may meet
# (open loop: 0 power; closed-loop speed: 0 RPM), the watchdog, then read back the watchdog,
# the operating modes and the firmware id. What each line expects back, in this order:
STARTUP_REPLIES = ("+", "+", "+", "+", "RWD", "MMOD", "FID")


def startup_lines(watchdog_ms: int) -> bytes:
    return (echo_command(False) + b"!G 1 0_!G 2 0\r" + watchdog_command(watchdog_ms)
            + b"~RWD\r~MMOD\r" + query("FID"))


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
