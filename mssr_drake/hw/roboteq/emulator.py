"""The Roboteq controller's side on a pseudo-terminal (docs/devices.md §3).

It behaves as the controller does from power-on: it echoes every character it accepts
(until ``^ECHOF 1``), takes ``_`` as a CR, is not case sensitive, answers ``+`` / ``-``
or ``NAME=a:b``, answers the byte 0x05 with 0x06, and runs its serial watchdog at
1000 ms, refreshed only by ``!`` commands. The motors run at the commanded speed (no
acceleration ramp), the encoder counters integrate them and wrap as signed 32-bit.

Read from other threads: ``rpm`` (what the motors run at now [RPM]), ``counts``
(the counters, unwrapped), ``echo``, ``watchdog_ms``, ``stopped_by_watchdog`` and
``stop_time`` (the monotonic time it last fired).
"""

import time

from mssr_drake.hw.emulators.pty import PtyDevice

# Framing [RQ "Communication Protocol Description"]: CR ends a command, "_" counts as one,
# other characters below 0x20 are ignored; 0x05 is answered 0x06 [RQ "Controller Present
# Check"].
_CR, _UNDERSCORE, _QRY, _ACK = 0x0D, 0x5F, 0x05, 0x06
_MAX_LINE = 128              # project choice: a longer command is refused (buffer unverified)
RESET_KEY = "321654987"      # [RQ "RESET"]: %RESET with this safety key
POWER_ON_WATCHDOG_MS = 1000  # [RQ "RWD"]: default 1000 = 1 s
WATCHDOG_MAX_MS = 65000      # [RQ "RWD"]: unsigned 16-bit, 0 … 65000
MOTOR_COMMAND_LIMIT = 1000   # [RQ commands list]: !G −1000 … 1000
SPEED_LIMIT = 65535          # [RQ V2.1 "S"]: ±65535 RPM (the ?S range; !S taken alike)
HISTORY_LENGTH = 16          # [RQ "Query History Commands"]: the last 16 queries
HISTORY_MAX_MS = 32000       # [RQ V2.0 "# nn"]: 1 … 32000 ms
# Operating modes [RQ "MMOD"; the codes as ROS drivers use them, ``^MMOD 1`` = closed-loop
# speed]: 0 open loop, 1 closed-loop speed, 2–6 the position / torque modes.
OPEN_LOOP, CLOSED_LOOP_SPEED, MODE_MAX = 0, 1, 6
# Hex codes the maker's API sends instead of names [RQ-api; RQ "RWD" HexCode 08, "ECHOF"
# HexCode 09 (V2.0); RQ-api for FID's $1E, docs/devices.md §3].
_HEX_NAMES = {"$1E": "FID", "$08": "RWD", "$09": "ECHOF"}
_INT32 = 2**32


def wrap_int32(value: int) -> int:
    """A counter's value as the controller's signed 32-bit register holds it."""
    return (int(value) + 2**31) % _INT32 - 2**31


class RoboteqEmulator(PtyDevice):
    """``counts_per_revolution``: encoder counts per wheel turn; ``max_rpm``: the
    controller's MXRPM (``!G 1000`` runs at it in closed-loop speed mode);
    ``operating_mode``: MMOD of both channels at power-on (1, closed-loop speed);
    ``battery_volts``; ``firmware``: the FID text."""

    def __init__(self, *, counts_per_revolution: int = 8192, max_rpm: int = 1000,
                 operating_mode: int = CLOSED_LOOP_SPEED, battery_volts: float = 24.0,
                 firmware: str = "Roboteq v2.0 SDC2XXX 07/08/2019", channels: int = 2):
        super().__init__()
        self.cpr, self.channels = counts_per_revolution, channels
        self.battery_volts, self.firmware = battery_volts, firmware
        self.factory = {"max_rpm": int(max_rpm), "mode": int(operating_mode)}
        self.counts = [0.0] * channels       # at power-on: 0 (docs/devices.md §3: unverified)
        self.stop_time = None
        self.speed_commands = 0              # valid !S taken, since the emulator started
        self._power_on()

    # --- state

    def power_cycle(self) -> None:
        """Off and on again (for the tests): the power-on state, counters at 0."""
        self._power_on()

    def _power_on(self) -> None:
        """The state after power-on and after ``%RESET`` [RQ-kb; RQ "Character Echo", "RWD"]."""
        now = time.monotonic()
        self.echo = True
        self.watchdog_ms = POWER_ON_WATCHDOG_MS
        self.mode = [self.factory["mode"]] * self.channels
        self.max_rpm = [self.factory["max_rpm"]] * self.channels
        self.setpoint = [0.0] * self.channels    # what the motors are commanded to [RPM]
        self.rpm = [0.0] * self.channels         # what they run at now [RPM]
        self.counts = [0.0] * self.channels
        self.emergency_stopped = False
        self.stopped_by_watchdog = False
        self.last_command = now
        self.history, self.history_next = [], 0
        self.history_ms, self.history_due = 0, None
        self._line = bytearray()
        self._bad = False
        self._last_tick = now

    def _run_motors(self) -> None:
        """The motors follow the commands unless stopped (watchdog, emergency stop)."""
        if self.stopped_by_watchdog or self.emergency_stopped:
            self.rpm = [0.0] * self.channels
        else:
            self.rpm = [max(-m, min(m, s)) if mode in (OPEN_LOOP, CLOSED_LOOP_SPEED) else 0.0
                        for s, m, mode in zip(self.setpoint, self.max_rpm, self.mode)]

    def _integrate(self, now: float) -> None:
        dt, self._last_tick = now - self._last_tick, now
        for k in range(self.channels):
            self.counts[k] += self.rpm[k] / 60.0 * self.cpr * dt

    # --- bytes in

    def on_bytes(self, data: bytes) -> None:
        out = bytearray()
        for byte in data:
            if byte == _QRY:
                out.append(_ACK)
            elif byte in (_CR, _UNDERSCORE):
                if self.echo:
                    out.append(byte)
                out += self._end_of_command()
            elif byte < 0x20:
                continue                     # ignored, not echoed
            else:
                if self.echo and byte < 0x7F:
                    out.append(byte)         # every valid character is echoed
                if byte >= 0x7F or len(self._line) >= _MAX_LINE:
                    self._bad = True
                else:
                    self._line.append(byte)
        if out:
            self.send(bytes(out))

    def _end_of_command(self) -> bytes:
        text, bad = self._line.decode("ascii").strip().upper(), self._bad
        self._line, self._bad = bytearray(), False
        if not text and not bad:
            return b""                       # an empty command: nothing (unverified)
        self._integrate(time.monotonic())    # the counts run on between ticks
        reply = None if bad else self._execute(text)
        return b"-\r" if reply is None else reply

    # --- commands

    def _execute(self, text: str):
        """The reply to one command (bytes; empty: none), or None for ``-``."""
        prefix, parts = text[0], text[1:].split()
        if prefix == "#":
            return self._history_command(parts)
        handler = {"!": self._runtime, "?": self._query, "^": self._set_config,
                   "~": self._read_config, "%": self._maintenance}.get(prefix)
        if handler is None or not parts:
            return None
        name, args = _HEX_NAMES.get(parts[0], parts[0]), parts[1:]
        if prefix != "%":
            try:
                args = [int(a) for a in args]
            except ValueError:
                return None
        reply = handler(parts[0], name, args)
        if prefix == "?" and reply is not None:
            self._remember(text)
        return reply

    def _channel(self, args, k: int = 0):
        """The channel (0-based) in ``args[k]``, or None when it is not one."""
        if len(args) <= k or not 1 <= args[k] <= self.channels:
            return None
        return args[k] - 1

    def _runtime(self, sent, name, args):
        """``!`` commands [RQ commands list; RQ-py]; a valid one refreshes the watchdog and
        resumes after a timeout [RQ "RWD"]."""
        c = self._channel(args)
        if name == "G" and len(args) == 2 and c is not None \
                and -MOTOR_COMMAND_LIMIT <= args[1] <= MOTOR_COMMAND_LIMIT:
            # closed-loop speed: ‰ of max RPM; open loop: ‰ of full power, which the
            # unloaded motor turns into the same fraction of its top speed (a model)
            if not self.emergency_stopped:
                self.setpoint[c] = args[1] / MOTOR_COMMAND_LIMIT * self.max_rpm[c]
        elif name == "S" and len(args) == 2 and c is not None \
                and -SPEED_LIMIT <= args[1] <= SPEED_LIMIT:
            # RPM in closed-loop speed mode; in the other modes taken, without effect on
            # the motor (docs/devices.md §3: unverified; RQ "S": a position mode's move speed)
            self.speed_commands += 1
            if not self.emergency_stopped and self.mode[c] == CLOSED_LOOP_SPEED:
                self.setpoint[c] = float(args[1])
        elif name == "MS" and len(args) == 1 and c is not None:
            self.setpoint[c] = 0.0
        elif name == "EX" and not args:
            self.emergency_stopped, self.setpoint = True, [0.0] * self.channels
        elif name == "MG" and not args:
            self.emergency_stopped = False
        else:
            return None
        self.last_command, self.stopped_by_watchdog = time.monotonic(), False
        self._run_motors()
        return b"+\r"

    def _values(self, name):
        if name == "C":
            return [wrap_int32(round(c)) for c in self.counts]
        if name == "S":
            return [int(round(r)) for r in self.rpm]
        if name == "A":                      # motor amps ×10: a no-load model, 0 at rest
            return [int(round(10 * (0.5 + 4.5 * abs(r) / m))) if r else 0
                    for r, m in zip(self.rpm, self.max_rpm)]
        if name == "V":                      # internal, battery [V ×10]; 5 V output [mV]
            return [int(round(10 * self.battery_volts)), int(round(10 * self.battery_volts)),
                    5000]
        return None

    def _query(self, sent, name, args):
        """``?`` queries: all channels ``:``-separated, or one [RQ V2.1 "Runtime Queries"];
        the answer carries the name as sent (``?$1E`` → ``$1E=``, as RQ-api reads it)."""
        if name == "FID":
            return f"{sent}={self.firmware}\r".encode() if not args else None
        if name == "FF":                     # fault flags: one value, none set
            return f"{sent}=0\r".encode() if not args else None
        values = self._values(name)
        if values is None or len(args) > 1:
            return None
        if args:
            if not 1 <= args[0] <= len(values):
                return None
            values = [values[args[0] - 1]]
        return (f"{sent}=" + ":".join(str(v) for v in values) + "\r").encode()

    def _set_config(self, sent, name, args):
        """``^`` configuration [RQ "RWD", "ECHOF", "MMOD", "MXRPM"]."""
        if name == "RWD" and len(args) == 1 and 0 <= args[0] <= WATCHDOG_MAX_MS:
            self.watchdog_ms = args[0]
            self.last_command = time.monotonic()
        elif name == "ECHOF" and len(args) == 1 and args[0] in (0, 1):
            self.echo = args[0] == 0         # 1: echo off (its own line was echoed already)
        elif name == "MMOD" and len(args) == 2 and self._channel(args) is not None \
                and 0 <= args[1] <= MODE_MAX:
            self.mode[args[0] - 1] = args[1]
            self._run_motors()
        elif name == "MXRPM" and len(args) == 2 and self._channel(args) is not None \
                and 10 <= args[1] <= SPEED_LIMIT:
            self.max_rpm[args[0] - 1] = args[1]
        else:
            return None
        return b"+\r"

    def _read_config(self, sent, name, args):
        per_channel = {"MMOD": self.mode, "MXRPM": self.max_rpm}
        if name in ("RWD", "ECHOF") and not args:
            value = self.watchdog_ms if name == "RWD" else int(not self.echo)
            return f"{sent}={value}\r".encode()
        if name in per_channel and len(args) <= 1:
            values = per_channel[name]
            if args:
                c = self._channel(args)
                if c is None:
                    return None
                values = [values[c]]
            return (f"{sent}=" + ":".join(str(v) for v in values) + "\r").encode()
        return None

    def _maintenance(self, sent, name, args):
        if name == "RESET" and args == [RESET_KEY]:
            self._power_on()                 # as at power-on; no answer [RQ "RESET"]
            return b""
        return None

    # --- query history [RQ "Query History Commands"]

    def _remember(self, text: str) -> None:
        self.history = (self.history + [text])[-HISTORY_LENGTH:]

    def _history_command(self, parts):
        """``# C`` clears the history and stops it; ``# nn`` repeats it, one query every
        nn ms; ``#`` answers the next query of it once."""
        if not parts:
            return self._history_reply()
        if parts == ["C"]:
            self.history, self.history_ms, self.history_due = [], 0, None
            return b""                       # "Reply: None"
        if len(parts) == 1 and parts[0].isdigit() and 1 <= int(parts[0]) <= HISTORY_MAX_MS:
            self.history_ms = int(parts[0])
            self.history_due = time.monotonic() + self.history_ms / 1000
            return b""
        return None

    def _history_reply(self):
        if not self.history:
            return None
        text = self.history[self.history_next % len(self.history)]
        self.history_next += 1
        parts = text[1:].split()
        return self._query(parts[0], _HEX_NAMES.get(parts[0], parts[0]),
                           [int(a) for a in parts[1:]])

    def _history_step(self, now: float) -> None:
        if not self.history_ms or not self.history or now < self.history_due:
            return
        self.history_due = now + self.history_ms / 1000
        reply = self._history_reply()
        if reply:
            self.send(reply)

    # --- time

    def on_tick(self) -> None:
        now = time.monotonic()
        self._integrate(now)
        if self.watchdog_ms and not self.stopped_by_watchdog \
                and now - self.last_command > self.watchdog_ms / 1000:
            # [RQ "RWD"]: the motors stop; the controller stays active
            self.stopped_by_watchdog, self.stop_time = True, now
            self._run_motors()
        self._history_step(now)
