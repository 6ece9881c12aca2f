"""The Maestro's side on a pseudo-terminal (docs/devices.md §2): its USB Command Port.

All three protocols at once (compact, Pololu with its device number, Mini SSC), the CRC
mode, every command of docs/devices.md §2 with its answer, the error register (set by the
faults that :class:`CommandParser`, the Maestro's reading of the host's bytes, finds and by
the serial timeout; cleared by Get Errors) and the homing on an error. Power-on, unless
told otherwise: serial mode "USB Dual Port", which is *not* the factory's "UART, detect
baud rate" [MAE §3 "Default settings"; docs/devices.md §2]. In the factory mode the USB
Command Port (this pty) is not read at all, so the robot's Maestro must be set to USB Dual
Port before the robot can use it, and the emulator starts as that configured Maestro
(``serial_mode="uart"`` gives the factory's deaf Command Port). The other settings are the
factory's: every channel a servo, 992–2000 µs, "On startup or error" Off (no pulses), no
speed or acceleration limit, device number 12, CRC and serial timeout off, an empty script.

Each channel moves to its target within its speed and acceleration limits, in the units
of the 20 ms period [MAE §5.e]: speed (0.25 µs)/(10 ms), acceleration (0.25 µs)/(10 ms)/
(80 ms); with neither, its position is its target at once, and a channel that was sending
no pulses jumps to its first target [MAE §5.e "Go Home"]. ``target`` and ``position``
give the channels that send pulses [¼ µs]; ``errors`` is the register.
"""

import dataclasses as dc
import math
import threading
import time

from mssr_drake.hw.emulators.pty import PtyDevice
from mssr_drake.hw.maestro import protocol as maestro
from mssr_drake.hw.maestro.protocol import (
    CHANNEL_COMMANDS,
    DATA_BYTES,
    DEFAULT_DEVICE_NUMBER,
    GET_POSITION,
    MAX_CHANNELS,
    MINI_ONLY,
    MINI_SSC,
    POLOLU,
    SERIAL_CRC,
    SERIAL_PROTOCOL,
    SET_MULTIPLE_TARGETS,
    SET_TARGET,
    MaestroError,
    crc7,
    unpack14,
)

SPEED_UNIT_US_PER_S = 25.0            # (0.25 µs)/(10 ms) [MAE §5.e]
#: An accelerating channel is moved in steps of at most this [s] (its braking is exact to
#: within one).
ACCEL_STEP_S = 0.002
ACCELERATION_UNIT_US_PER_S2 = 312.5   # (0.25 µs)/(10 ms)/(80 ms) [MAE §5.e]
SERIAL_MODES = ("usb_dual_port", "usb_chained", "uart")   # [MAE §5.a]


# --- the device side: packets from the host's bytes

@dc.dataclass(frozen=True)
class Command:
    """One packet the Maestro obeys: ``code`` the compact command byte (or ``MINI_SSC``),
    ``data`` its data bytes (a Mini SSC packet's: the channel and the 8-bit value),
    ``protocol`` "compact", "pololu" or "mini_ssc"."""

    code: int
    data: tuple
    protocol: str = "compact"

    def value(self, at: int = 1) -> int:
        """The 14-bit value in data bytes ``at``, ``at + 1``."""
        return unpack14(self.data[at], self.data[at + 1])


@dc.dataclass(frozen=True)
class Fault:
    """An error the bytes caused: ``bit`` of the error register [MAE §4.e]."""

    bit: int


class CommandParser:
    """The Maestro's reading of its serial input: the packets of all three protocols at once
    (``feed`` returns, in order, each :class:`Command` it obeys and each :class:`Fault`).

    A command byte that cuts a packet short, an unknown command byte, a data byte outside a
    packet, or a channel the Maestro does not have is a serial protocol error (bit 4)
    [MAE §4.e; the last two: this project's reading]; the bytes up to the next command byte
    are then dropped. A Pololu packet for another device number is ignored, its data bytes
    with it [MAE §5.c]. In CRC mode a bad CRC byte drops the packet, bit 3 [MAE §5.d]. A Mini
    SSC packet takes any byte but ``FF`` as data [MAE §5.c; Pololu forum] and answers to
    the addresses ``mini_ssc_offset`` … + channels − 1 [MAE §5.e].
    """

    def __init__(self, *, device_number: int = DEFAULT_DEVICE_NUMBER, crc: bool = False,
                 channels: int = MAX_CHANNELS, mini_ssc_offset: int = 0):
        if channels not in (6, 12, 18, 24):
            raise MaestroError(f"Maestro: {channels} channels (a Maestro has 6, 12, 18 or 24)")
        self.device_number, self.crc = device_number, crc
        self.channels, self.mini_ssc_offset = channels, mini_ssc_offset
        self._reset()

    def _reset(self, *, skip: bool = False):
        self.packet = bytearray()        # the packet so far (AA and the device number too)
        self.protocol = None             # "compact", "pololu", "mini_ssc" while in a packet
        self.code = None
        self.need = 0                    # data bytes still to come (then the CRC byte)
        self.skip = skip                 # dropping data bytes up to the next command byte

    def known(self, code: int) -> bool:
        return code in DATA_BYTES and (self.channels > 6 or code not in MINI_ONLY)

    def feed(self, data: bytes) -> list:
        out = []
        for b in data:
            self._byte(b, out)
        return out

    def _byte(self, b: int, out: list) -> None:
        if self.protocol == "mini_ssc":
            if b == MINI_SSC:                     # a new Mini SSC packet cuts this one
                out.append(Fault(SERIAL_PROTOCOL))
                self._start(b, out)
                return
            self.packet.append(b)
            if len(self.packet) == 3:
                address, value = self.packet[1], self.packet[2]
                self._reset()
                channel = address - self.mini_ssc_offset
                if 0 <= channel < self.channels:  # (another controller's address: ignored)
                    out.append(Command(MINI_SSC, (channel, value), "mini_ssc"))
            return
        if b & 0x80:
            if self.protocol is not None:         # a packet cut short by a command byte
                out.append(Fault(SERIAL_PROTOCOL))
            self._start(b, out)
            return
        if self.skip:
            return
        if self.protocol is None:                 # a data byte outside any packet
            out.append(Fault(SERIAL_PROTOCOL))
            self._reset(skip=True)
            return
        self.packet.append(b)
        if self.protocol == "pololu" and len(self.packet) == 2:
            return                                # the device number
        if self.protocol == "pololu" and len(self.packet) == 3:
            if self.packet[1] != self.device_number:
                self._reset(skip=True)            # for another device: ignored
                return
            self._command(b | 0x80, out)
            return
        self.need -= 1
        if self.code == SET_MULTIPLE_TARGETS and len(self._data()) == 1:
            self.need += 2 * b                    # n targets, two bytes each
        if self.need == 0:
            self._complete(out)
        elif self.need < 0:                       # the CRC byte
            self._check_crc(out)

    def _start(self, b: int, out: list) -> None:
        self._reset()
        self.packet.append(b)
        if b == POLOLU:
            self.protocol = "pololu"
        elif b == MINI_SSC:
            self.protocol = "mini_ssc"
        else:
            self.protocol = "compact"
            self._command(b, out)

    def _command(self, code: int, out: list) -> None:
        if not self.known(code):
            out.append(Fault(SERIAL_PROTOCOL))
            self._reset(skip=True)
            return
        self.code, self.need = code, DATA_BYTES[code]
        if self.need == 0:
            self._complete(out)

    def _data(self) -> bytes:
        return bytes(self.packet[3:] if self.protocol == "pololu" else self.packet[1:])

    def _complete(self, out: list) -> None:
        if self.crc:
            self.need = -1                        # the CRC byte comes next
            return
        self._emit(out)

    def _check_crc(self, out: list) -> None:
        crc = self.packet.pop()
        if crc7(bytes(self.packet)) != crc:
            out.append(Fault(SERIAL_CRC))         # [MAE §5.d]: ignored, bit 3
            self._reset()
            return
        self._emit(out)

    def _emit(self, out: list) -> None:
        code, data, protocol = self.code, self._data(), self.protocol
        self._reset()
        if code in CHANNEL_COMMANDS and data[0] >= self.channels:
            out.append(Fault(SERIAL_PROTOCOL))
            return
        if code == SET_MULTIPLE_TARGETS and (data[0] == 0
                                             or data[1] + data[0] > self.channels):
            out.append(Fault(SERIAL_PROTOCOL))
            return
        out.append(Command(code, tuple(data), protocol))


class CommandStream:
    """The Set Target and Get Position commands among the host's bytes, as
    ("target", channel, value) and ("position?", channel) tuples: a view of
    :class:`CommandParser` (at its defaults) for the codec tests; ``skipped`` counts the
    other packets and the faults."""

    def __init__(self):
        self.parser = CommandParser()
        self.skipped = 0

    def feed(self, data: bytes) -> list[tuple]:
        out = []
        for item in self.parser.feed(data):
            if isinstance(item, Command) and item.code == SET_TARGET:
                out.append(("target", item.data[0], item.value()))
            elif isinstance(item, Command) and item.code == GET_POSITION:
                out.append(("position?", item.data[0]))
            else:
                self.skipped += 1
        return out


def mini_ssc_target(value: int, *, neutral_us: float = 1500.0, range_us: float = 476.25) -> int:
    """The target [¼ µs] of a Mini SSC value: 127 the neutral, 0 / 254 neutral ∓ range
    [MAE §5.e; defaults MAE §3 "Default settings"]."""
    return int(round(4 * (neutral_us + (value - 127) / 127 * range_us)))


# --- the Maestro

class MaestroEmulator(PtyDevice):
    """A Maestro with ``channels`` servo channels on a pty.

    ``start_us``: every channel's "On startup or error" setting — None (Off: no pulses),
    "ignore" (Ignore: an error leaves it), or a pulse [µs] (Go to; held within the limits).
    ``speed_us_per_s`` and
    ``acceleration_us_per_s2``: the stored speed and acceleration (0: none). ``min_us`` /
    ``max_us``: the channels' limits (a target beyond is held at them); ``neutral_us`` /
    ``range_us``: the Mini SSC mapping; ``device_number``, ``crc``, ``mini_ssc_offset``,
    ``serial_timeout_s`` (0: off): the serial settings. ``serial_mode``: "usb_dual_port" or
    "usb_chained" obey the Command Port (this pty); "uart" ignores it [MAE §5.a]. The
    default is "usb_dual_port", the mode the robot's Maestro must be set to; the factory's
    "UART, detect baud rate" is "uart" here (its Command Port is not read).
    ``errors``: the register at start (what a previous session left); ``script``: a stored
    script that loops until stopped, running from power-on.
    """

    def __init__(self, *, start_us: float | str | None = None, speed_us_per_s: float = 0.0,
                 acceleration_us_per_s2: float = 0.0,
                 device_number: int = maestro.DEFAULT_DEVICE_NUMBER, crc: bool = False,
                 channels: int = maestro.MAX_CHANNELS, min_us: float = 992.0,
                 max_us: float = 2000.0, neutral_us: float = 1500.0, range_us: float = 476.25,
                 mini_ssc_offset: int = 0, serial_timeout_s: float = 0.0,
                 serial_mode: str = "usb_dual_port", errors: int = 0, script: bool = False,
                 tick: float = 0.005, seed: int = 0):
        super().__init__(tick=tick, seed=seed)
        if serial_mode not in SERIAL_MODES:
            raise maestro.MaestroError(f"Maestro emulator: serial mode {serial_mode!r} "
                                       f"(one of {', '.join(SERIAL_MODES)})")
        self.parser = CommandParser(device_number=device_number, crc=crc,
                                            channels=channels, mini_ssc_offset=mini_ssc_offset)
        self.channels, self.serial_mode = channels, serial_mode
        self.home = start_us
        self.limits = (int(round(4 * min_us)), int(round(4 * max_us)))
        self.neutral_us, self.range_us = neutral_us, range_us
        self.serial_timeout_s = serial_timeout_s
        self.speed = [int(round(speed_us_per_s / SPEED_UNIT_US_PER_S))] * channels
        self.acceleration = [min(int(round(acceleration_us_per_s2
                                           / ACCELERATION_UNIT_US_PER_S2)),
                                 maestro.MAX_ACCELERATION)] * channels
        self.targets = [0] * channels            # ¼ µs; 0: no pulses
        self.positions = [0.0] * channels
        self.velocity = [0.0] * channels         # ¼ µs / s, signed
        self.errors = errors
        self.script, self.script_running = script, script
        self.pwm = None                          # (on time, period) [1/48 µs]
        self.obeyed = 0                          # packets obeyed
        self.faults = 0                          # errors raised
        self._lock = threading.RLock()
        self._last = self._last_command = time.monotonic()
        if isinstance(start_us, (int, float)):
            self.targets = [self._limit(int(round(4 * start_us)))] * channels
            self.positions = [float(t) for t in self.targets]

    # --- what tests and the emulated robot read

    @property
    def target(self) -> dict:
        """The targets [¼ µs] of the channels that send pulses."""
        with self._lock:
            return {ch: t for ch, t in enumerate(self.targets) if t}

    @property
    def position(self) -> dict:
        """The positions [¼ µs] of the channels that send pulses (Get Position: 0 for the
        others)."""
        with self._lock:
            self._advance(time.monotonic())
            return {ch: p for ch, p in enumerate(self.positions) if p}

    def inject(self, data: bytes) -> None:
        """Bytes on the Maestro's input that the host did not send (noise on the line)."""
        with self._lock:
            self._receive(data)

    # --- the device

    def on_bytes(self, data: bytes) -> None:
        if self.serial_mode == "uart":          # the Command Port is not read [MAE §5.a]
            return
        with self._lock:
            self._receive(data)

    def on_tick(self) -> None:
        with self._lock:
            now = time.monotonic()
            self._advance(now)
            if self.serial_timeout_s > 0 and now - self._last_command > self.serial_timeout_s:
                self._last_command = now
                self._fault(maestro.SERIAL_TIMEOUT)      # [MAE §4.e]

    def _receive(self, data: bytes) -> None:
        self._advance(time.monotonic())
        for item in self.parser.feed(data):
            if isinstance(item, Fault):
                self._fault(item.bit)
            else:
                self._last_command = time.monotonic()
                self.obeyed += 1
                self._execute(item)

    def _fault(self, bit: int) -> None:
        """[MAE §4.e]: the bit is set and every servo goes home."""
        self.errors |= bit
        self.faults += 1
        self._go_home()

    def _go_home(self) -> None:
        if self.home == "ignore":
            return
        for ch in range(self.channels):
            self._set_target(ch, 0 if self.home is None else int(round(4 * self.home)))

    def _limit(self, target: int) -> int:
        lo, hi = self.limits
        return min(max(target, lo), hi)

    def _set_target(self, ch: int, target: int) -> None:
        if target == 0:                          # [MAE §5.e]: no pulses
            self.targets[ch], self.positions[ch], self.velocity[ch] = 0, 0.0, 0.0
            return
        target = self._limit(target)
        self.targets[ch] = target
        if self.positions[ch] == 0 or (self.speed[ch] == 0 and self.acceleration[ch] == 0):
            self.positions[ch], self.velocity[ch] = float(target), 0.0

    def _moving(self) -> bool:
        return any(self.targets[ch] and self.positions[ch] != self.targets[ch]
                   for ch in range(self.channels))

    def _execute(self, cmd: Command) -> None:
        code, data = cmd.code, cmd.data
        if code == maestro.SET_TARGET:
            self._set_target(data[0], cmd.value())
        elif code == maestro.MINI_SSC:
            self._set_target(data[0], mini_ssc_target(
                data[1], neutral_us=self.neutral_us, range_us=self.range_us))
        elif code == maestro.SET_MULTIPLE_TARGETS:
            for k in range(data[0]):
                self._set_target(data[1] + k, cmd.value(2 + 2 * k))
        elif code == maestro.SET_SPEED:
            self.speed[data[0]] = cmd.value()
        elif code == maestro.SET_ACCELERATION:
            self.acceleration[data[0]] = min(cmd.value(), maestro.MAX_ACCELERATION)
        elif code == maestro.SET_PWM:
            self.pwm = (cmd.value(0), cmd.value(2))
        elif code == maestro.GET_POSITION:
            self.send(int(round(self.positions[data[0]])).to_bytes(2, "little"))
        elif code == maestro.GET_MOVING_STATE:
            self.send(bytes([1 if self._moving() else 0]))
        elif code == maestro.GET_ERRORS:
            self.send(self.errors.to_bytes(2, "little"))
            self.errors = 0
        elif code == maestro.GO_HOME:
            self._go_home()
        elif code == maestro.STOP_SCRIPT:
            self.script_running = False
        elif code in (maestro.RESTART_SCRIPT, maestro.RESTART_SCRIPT_WITH_PARAMETER):
            self.script_running = self.script     # (an empty script ends at once)
        elif code == maestro.GET_SCRIPT_STATUS:
            self.send(bytes([0 if self.script_running else 1]))

    def _advance(self, now: float) -> None:
        dt, self._last = max(now - self._last, 0.0), now
        for ch in range(self.channels):
            target, p = self.targets[ch], self.positions[ch]
            if not target or p == target:
                self.velocity[ch] = 0.0
                continue
            distance, sign = abs(target - p), math.copysign(1.0, target - p)
            v_max = 100.0 * self.speed[ch] if self.speed[ch] else math.inf   # ¼ µs / s
            if self.acceleration[ch]:
                a = 1250.0 * self.acceleration[ch]                            # ¼ µs / s²
                u, step = max(sign * self.velocity[ch], 0.0), 0.0
                # (in steps of at most ACCEL_STEP_S: the braking speed is the one for the
                # distance left at each; over one long step — an emulator thread held up on a
                # loaded machine — the servo kept its speed to the end and arrived early)
                steps = max(1, math.ceil(dt / ACCEL_STEP_S))
                h = dt / steps
                for _ in range(steps):
                    before = u
                    u = min(before + a * h, v_max, math.sqrt(2 * a * max(distance - step, 0.0)))
                    step += 0.5 * (before + u) * h      # (exact while the speed ramps)
                    if step >= distance - 0.5:
                        break
            else:
                u = v_max
                step = u * dt
            # Get Position answers whole ¼ µs: within half of one the servo is there (else a
            # host that reads the target back would see it arrived while Get Moving State
            # still says it moves)
            if step >= distance - 0.5:
                self.positions[ch], self.velocity[ch] = float(target), 0.0
            else:
                self.positions[ch], self.velocity[ch] = p + sign * step, sign * u
