"""The Pololu Maestro servo controller (docs/devices.md §2): the codec (no I/O), the
device-side command parser, the driver, and the tilt LeafSystem.

Command bytes have bit 7 set, data bytes carry 7 bits each; a 14-bit value goes low 7 bits
first. Every command exists in the compact protocol (``cmd, data…``) and in the Pololu
protocol (``AA, device number, cmd & 7F, data…``), and the Maestro takes both, and the
Mini SSC form ``FF, address, value``, at the same time. With "Enable CRC" set, a CRC-7 byte
ends every packet but a Mini SSC one. Set Target ``84 ch lo hi`` (¼ µs; 0: no pulses),
Get Position ``90 ch`` answered by two bytes, low first; Get Errors ``A1`` answers the
error register (and clears it). The tilt mount's pitch maps linearly onto the servo's
pulse (:class:`ServoCalibration`).
"""

import collections
import dataclasses as dc
import math
import time

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from mssr_drake.errors import MssrError
from mssr_drake.hw.device_system import declare_sample_age
from mssr_drake.hw.link import LinkWatch
from mssr_drake.hw.probe import DeviceProbe, ProbeSession

# --- the protocol's constants

SET_TARGET = 0x84              # [MAE §5.e] 84 ch lo hi (¼ µs; 0 = stop pulses)
SET_MULTIPLE_TARGETS = 0x9F    # [MAE §5.e] 9F n first lo hi … (Mini Maestro 12/18/24 only)
SET_SPEED = 0x87               # [MAE §5.e] 87 ch lo hi: (0.25 µs)/(10 ms) at 20 ms; 0 unlimited
SET_ACCELERATION = 0x89        # [MAE §5.e] 89 ch lo hi: (0.25 µs)/(10 ms)/(80 ms), 0–255
SET_PWM = 0x8A                 # [MAE §5.e] 8A on-lo on-hi per-lo per-hi, 1/48 µs (Mini only)
GET_POSITION = 0x90            # [MAE §5.e] 90 ch -> position low 8 bits, high 8 bits
GET_MOVING_STATE = 0x93        # [MAE §5.e] 93 -> 00 none moving / 01 moving
GET_ERRORS = 0xA1              # [MAE §5.e] A1 -> bits 0–7, bits 8–15; clears the register
GO_HOME = 0xA2                 # [MAE §5.e] A2: every servo to its home (as on an error)
STOP_SCRIPT = 0xA4             # [MAE §5.f]
RESTART_SCRIPT = 0xA7          # [MAE §5.f] A7 subroutine
RESTART_SCRIPT_WITH_PARAMETER = 0xA8   # [MAE §5.f] A8 subroutine lo hi
GET_SCRIPT_STATUS = 0xAE       # [MAE §5.f] AE -> 00 running / 01 stopped
POLOLU = 0xAA                  # [MAE §5.c] AA, device number, cmd & 7F, data…
MINI_SSC = 0xFF                # [MAE §5.c, §5.e] FF, channel address 0–254, target 0–254
DEFAULT_DEVICE_NUMBER = 12     # [MAE §5.c; MAE §3 "Default settings"]
CRC7_POLYNOMIAL = 0x91         # [MAE §5.d; MAE-lib] CRC-7, LSB first
MAX_CHANNELS = 24              # [MAE §1] Micro 6, Mini 12 / 18 / 24
MAX_14_BITS = 0x3FFF           # two 7-bit data bytes [MAE §5.c]
MAX_ACCELERATION = 255         # [MAE §5.e]

#: The data bytes after each command byte [MAE §5.e, §5.f]; Set Multiple Targets has
#: 2 + 2 n (n its first data byte).
DATA_BYTES = {SET_TARGET: 3, SET_SPEED: 3, SET_ACCELERATION: 3, SET_PWM: 4, GET_POSITION: 1,
              GET_MOVING_STATE: 0, GET_ERRORS: 0, GO_HOME: 0, STOP_SCRIPT: 0,
              RESTART_SCRIPT: 1, RESTART_SCRIPT_WITH_PARAMETER: 3, GET_SCRIPT_STATUS: 0,
              SET_MULTIPLE_TARGETS: 2}
MINI_ONLY = (SET_MULTIPLE_TARGETS, SET_PWM)    # [MAE §5.e]: not on the Micro Maestro 6
#: The commands that answer, and with how many bytes [MAE §5.e, §5.f].
REPLY_BYTES = {GET_POSITION: 2, GET_MOVING_STATE: 1, GET_ERRORS: 2, GET_SCRIPT_STATUS: 1}
#: The commands whose first data byte is a channel number.
CHANNEL_COMMANDS = (SET_TARGET, SET_SPEED, SET_ACCELERATION, GET_POSITION)

#: The error register's bits [MAE §4.e]; bit 8 from a third-party header (docs/devices.md §2).
ERROR_BITS = {0: "serial_signal", 1: "serial_overrun", 2: "serial_rx_buffer_full",
              3: "serial_crc", 4: "serial_protocol", 5: "serial_timeout",
              6: "script_stack", 7: "script_call_stack", 8: "script_program_counter"}
SERIAL_SIGNAL, SERIAL_OVERRUN, SERIAL_RX_BUFFER_FULL, SERIAL_CRC, SERIAL_PROTOCOL, \
    SERIAL_TIMEOUT = (1 << b for b in range(6))
ERROR_MASK = sum(1 << b for b in ERROR_BITS)


class MaestroError(MssrError, ValueError):
    """A command or reply that the Maestro's protocol cannot carry."""


# --- the codec: plain functions

def crc7(data: bytes) -> int:
    """The Maestro's CRC-7 of a packet [MAE §5.d; MAE-lib]: LSB first, polynomial 0x91."""
    crc = 0
    for b in data:
        crc ^= b
        for _ in range(8):
            if crc & 1:
                crc ^= CRC7_POLYNOMIAL
            crc >>= 1
    return crc


def pack14(value: int) -> bytes:
    """A 14-bit value as two data bytes: bits 0–6, then bits 7–13 [MAE §5.e]."""
    if not 0 <= value <= MAX_14_BITS:
        raise MaestroError(f"Maestro: {value} does not fit two data bytes (0–{MAX_14_BITS})")
    return bytes([value & 0x7F, value >> 7])


def unpack14(low: int, high: int) -> int:
    """The 14-bit value of two data bytes (inverse of :func:`pack14`)."""
    if low > 0x7F or high > 0x7F:
        raise MaestroError(f"Maestro: {low:#04x} {high:#04x} are not data bytes")
    return low | (high << 7)


def encode_command(command: int, data: bytes = b"", *, device_number: int | None = None,
                   crc: bool = False) -> bytes:
    """One packet: compact (``device_number`` None) or Pololu (``AA, device number,
    command & 7F, data…``), with the CRC-7 byte last if ``crc`` [MAE §5.c, §5.d]."""
    if command not in DATA_BYTES:
        raise MaestroError(f"Maestro: no command {command:#04x}")
    if any(b > 0x7F for b in data):
        raise MaestroError(f"Maestro: data bytes are 0–0x7F, not {bytes(data).hex(' ')}")
    if device_number is None:
        packet = bytes([command]) + bytes(data)
    else:
        if not 0 <= device_number <= 0x7F:
            raise MaestroError(f"Maestro: device number {device_number} (0–127)")
        packet = bytes([POLOLU, device_number, command & 0x7F]) + bytes(data)
    return packet + bytes([crc7(packet)]) if crc else packet


def _channel(channel: int) -> int:
    if not 0 <= channel < MAX_CHANNELS:
        raise MaestroError(f"Maestro: channel {channel} (0–{MAX_CHANNELS - 1})")
    return channel


def set_target(channel: int, target_quarter_us: int, **form) -> bytes:
    """Set Target (¼ µs; 0 stops the pulses) [MAE §5.e]; ``form``: ``device_number``, ``crc``."""
    if not 0 <= target_quarter_us <= MAX_14_BITS:
        raise MaestroError(f"Maestro: target {target_quarter_us} (0–16383 quarter-µs)")
    return encode_command(SET_TARGET, bytes([_channel(channel)]) + pack14(target_quarter_us),
                          **form)


def set_multiple_targets(first_channel: int, targets, **form) -> bytes:
    """Set Multiple Targets: consecutive channels from ``first_channel`` [MAE §5.e]."""
    targets = list(targets)
    if not targets or first_channel + len(targets) > MAX_CHANNELS:
        raise MaestroError(f"Maestro: {len(targets)} targets from channel {first_channel}")
    data = bytes([len(targets), _channel(first_channel)])
    return encode_command(SET_MULTIPLE_TARGETS, data + b"".join(pack14(t) for t in targets),
                          **form)


def set_speed(channel: int, speed: int, **form) -> bytes:
    """Set Speed: (0.25 µs)/(10 ms) at the 20 ms period; 0 unlimited [MAE §5.e]."""
    return encode_command(SET_SPEED, bytes([_channel(channel)]) + pack14(speed), **form)


def set_acceleration(channel: int, acceleration: int, **form) -> bytes:
    """Set Acceleration: (0.25 µs)/(10 ms)/(80 ms), 0–255; 0 unlimited [MAE §5.e]."""
    if not 0 <= acceleration <= MAX_ACCELERATION:
        raise MaestroError(f"Maestro: acceleration {acceleration} (0–255)")
    return encode_command(SET_ACCELERATION, bytes([_channel(channel)]) + pack14(acceleration),
                          **form)


def get_position(channel: int, **form) -> bytes:
    return encode_command(GET_POSITION, bytes([_channel(channel)]), **form)


def get_moving_state(**form) -> bytes:
    return encode_command(GET_MOVING_STATE, **form)


def get_errors(**form) -> bytes:
    return encode_command(GET_ERRORS, **form)


def go_home(**form) -> bytes:
    return encode_command(GO_HOME, **form)


def get_script_status(**form) -> bytes:
    return encode_command(GET_SCRIPT_STATUS, **form)


def mini_ssc(address: int, value: int) -> bytes:
    """The Mini SSC form ``FF, address, value`` (0–254 each; no CRC) [MAE §5.c, §5.e]."""
    if not (0 <= address <= 254 and 0 <= value <= 254):
        raise MaestroError(f"Maestro: Mini SSC address {address}, value {value} (0–254)")
    return bytes([MINI_SSC, address, value])


def decode_position(reply: bytes) -> int:
    """A Get Position answer: 16 bits, low byte first [MAE §5.e]."""
    if len(reply) != 2:
        raise MaestroError(f"Maestro: a position is 2 bytes, not {len(reply)}")
    return reply[0] | (reply[1] << 8)


def decode_errors(reply: bytes) -> int:
    """A Get Errors answer: bits 0–7, then 8–15 [MAE §5.e]; a bit the Maestro does not
    define is a corrupted answer."""
    if len(reply) != 2:
        raise MaestroError(f"Maestro: the error register is 2 bytes, not {len(reply)}")
    bits = reply[0] | (reply[1] << 8)
    if bits & ~ERROR_MASK:
        raise MaestroError(f"Maestro: error register {bits:#06x} has bits no Maestro sets")
    return bits


def error_names(bits: int) -> list[str]:
    """The names of the error register's bits that are set, low bit first."""
    return [name for b, name in ERROR_BITS.items() if bits & (1 << b)]


def mini_ssc_target(value: int, *, neutral_us: float = 1500.0, range_us: float = 476.25) -> int:
    """The target [¼ µs] of a Mini SSC value: 127 the neutral, 0 / 254 neutral ∓ range
    [MAE §5.e; defaults MAE §3 "Default settings"]."""
    return int(round(4 * (neutral_us + (value - 127) / 127 * range_us)))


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


# --- the mount's calibration

@dc.dataclass(frozen=True)
class ServoCalibration:
    """Pitch ⇄ pulse: ``centre_us`` at 0°, ``us_per_degree`` nose up, within the limits."""

    centre_us: float = 1500.0
    us_per_degree: float = 10.0
    min_us: float = 1000.0
    max_us: float = 2000.0

    def target(self, pitch_rad: float) -> int:
        us = self.centre_us + self.us_per_degree * math.degrees(pitch_rad)
        if not self.min_us <= us <= self.max_us:
            raise MaestroError(f"Maestro: pitch {math.degrees(pitch_rad):.1f}° needs {us:.0f} µs, "
                               f"outside [{self.min_us:g}, {self.max_us:g}]")
        return int(round(4 * us))

    def pitch(self, target_quarter_us: int) -> float:
        return math.radians((target_quarter_us / 4.0 - self.centre_us) / self.us_per_degree)


# --- the driver and the LeafSystem (host side)

#: The speed the driver sets [(0.25 µs)/(10 ms)]: 80 = 2000 µs/s, 100 µs (10°) in 50 ms —
#: slower than a hobby servo slews (≈ 60° in 0.15–0.2 s at 10 µs/°), so the Maestro's
#: position, which is the pulse it sends, stays where the servo is.
DRIVER_SPEED = 80


class MaestroDriver:
    """The tilt servo on a Maestro channel, over a SerialLink.

    ``device_number``: None speaks the compact protocol (a Maestro alone on its Command
    Port), a number the Pololu protocol (Maestros chained on one line, or a UART in
    detect-baud mode, whose first ``AA`` is the baud byte) [MAE §5.a, §5.c]. ``crc``: the
    Maestro's "Enable CRC" is set. ``speed``, ``acceleration``: what the driver sets on its
    channel at start-up, whatever the stored settings or a previous process left (None:
    leave the device's); they are set again after the link reopens (a replugged Maestro
    starts anew) and after an error the device reports (its bytes may have been lost).

    Each request is Set Target (if any), Get Position and Get Errors in one write; the
    first error register read after a (re)start is what the power-on or a previous process
    left (``errors_at_start``); later ones count in ``device_errors`` by name. Answers are
    taken in request order, late ones too (a late Get Errors answer read as the next
    request's position would hide an error); what has not come within
    :attr:`ANSWER_TIMEOUT` of its request, on the link's clock, is given up (its request
    counted in ``unanswered``) with any part of it that came.
    """

    #: [s] how long an answer is waited for: the Maestro answers at once [MAE §5.e]; this
    #: covers a loaded host and a USB frame or two (a choice).
    ANSWER_TIMEOUT = 0.2

    def __init__(self, link, *, channel: int = 0, calibration: ServoCalibration | None = None,
                 device_number: int | None = None, crc: bool = False,
                 speed: int | None = DRIVER_SPEED, acceleration: int | None = 0):
        self.link, self.channel = link, _channel(channel)
        self.calibration = calibration or ServoCalibration()
        if device_number is not None and not 0 <= device_number <= 0x7F:
            raise MaestroError(f"Maestro: device number {device_number} (0–127)")
        self.form = {"device_number": device_number, "crc": crc}
        self.settings = b""
        if speed is not None:
            self.settings += set_speed(channel, speed, **self.form)
        if acceleration is not None:
            self.settings += set_acceleration(channel, acceleration, **self.form)
        self.buffer = bytearray()
        # ("position" / "errors", the link time of its request), in request order
        self.expected = collections.deque()
        self.clamped = 0
        self.bad_positions = 0               # positions outside the calibrated range
        self.bad_registers = 0               # error registers with bits no Maestro sets
        self.off = 0                         # positions of 0: the channel sent no pulses
        self.unanswered = 0                  # requests whose answers had not all come
        self.errors_at_start = None          # names, once read
        self.device_errors = collections.Counter()
        self._link_watch = LinkWatch()       # the settings are due on a new link
        self._settings_due = True
        self._fresh = True
        self._positions = []

    def command_pitch(self, pitch_rad: float) -> None:
        """Sets the target (clamped to the servo's range; counted) and asks the position."""
        cal = self.calibration
        # (sorted: a servo mounted the other way has a negative µs per degree)
        lo, hi = sorted(math.radians((u - cal.centre_us) / cal.us_per_degree)
                        for u in (cal.min_us, cal.max_us))
        if not lo <= pitch_rad <= hi:
            self.clamped += 1
            pitch_rad = min(max(pitch_rad, lo), hi)
        # (the pulse held within the range too: a clamped pitch's round trip through
        # degrees may land a rounding error outside it)
        us = min(max(cal.centre_us + cal.us_per_degree * math.degrees(pitch_rad), cal.min_us),
                 cal.max_us)
        self.request(int(round(4 * us)))

    def request(self, target: int | None = None) -> None:
        """One request: the settings if due, then Set Target (``target`` ¼ µs, if given),
        Get Position and Get Errors."""
        self._receive()                     # late answers to earlier requests still count
        now, given_up = getattr(self.link, "read_time", math.nan), set()
        # (not a number: a link with no clock; every answer missing now is given up)
        while self.expected and not now - self.expected[0][1] < self.ANSWER_TIMEOUT:
            given_up.add(self.expected.popleft()[1])
        if given_up:
            self.unanswered += len(given_up)
            self.buffer.clear()             # (the part of an answer that came is theirs)
        if self._link_watch.renewed(self.link):   # the first request, or the port reopened
            self._settings_due, self._fresh = True, True
        if self._settings_due and self.settings:
            self._settings_due = not self.link.write(self.settings)
        batch = b"" if target is None else set_target(self.channel, target, **self.form)
        batch += get_position(self.channel, **self.form) + get_errors(**self.form)
        if self.link.write(batch):
            sent = getattr(self.link, "write_time", math.nan)
            self.expected.extend((kind, sent) for kind in ("position", "errors"))

    def poll_positions(self) -> list[int]:
        """The channel's positions [¼ µs; 0: no pulses] that came since the last call."""
        self._receive()
        positions, self._positions = self._positions, []
        return positions

    def poll(self) -> float | None:
        """The newest position's pitch [rad] among the answers that came, or None; a value
        outside the servo's calibrated range (a corrupted answer) is dropped and counted, a
        0 (the channel sends no pulses: before the first target, or an error homed it to
        "Off") counted in ``off``."""
        pulses = [p for p in self.poll_positions() if p]
        return self.calibration.pitch(pulses[-1]) if pulses else None

    def _receive(self) -> None:
        self.buffer += self.link.read_available()
        while len(self.buffer) >= 2:        # both answers are two bytes
            reply = bytes(self.buffer[:2])
            del self.buffer[:2]
            # An answer no request of ours is waiting for (a late one) is read as a position.
            kind = self.expected.popleft()[0] if self.expected else "position"
            if kind == "position":
                self._position(decode_position(reply))
            else:
                self._errors(reply)

    def _position(self, p: int) -> None:
        cal = self.calibration
        if p == 0:
            self.off += 1
            self._positions.append(0)
        elif 4 * cal.min_us <= p <= 4 * cal.max_us:
            self._positions.append(p)
        else:
            self.bad_positions += 1
            self._resync()

    def _errors(self, reply: bytes) -> None:
        try:
            bits = decode_errors(reply)
        except MaestroError:
            self.bad_registers += 1
            self._resync()
            return
        if self._fresh:
            self.errors_at_start, self._fresh = error_names(bits), False
        else:
            self.device_errors.update(error_names(bits))
        if bits:
            self._settings_due = True       # an error may have eaten the settings' bytes

    def _resync(self) -> None:
        """After an answer no Maestro gives, what follows it is dropped up to the next request."""
        self.buffer.clear()
        self.expected.clear()

    def counters(self) -> dict:
        return {"implausible": self.bad_positions + self.bad_registers,
                "clamped": self.clamped, "off": self.off, "unanswered": self.unanswered,
                "device_errors": dict(self.device_errors),
                "errors_at_start": self.errors_at_start}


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


# --- mssr hw probe

def _probe(link, now) -> ProbeSession:
    driver = MaestroDriver(link, speed=None, acceleration=None)   # (reads; sets nothing)

    def poll():
        driver.request()
        time.sleep(0.02)
        cal = driver.calibration
        return [{"t": now(), "position_us": p / 4.0,
                 "pitch_deg": math.degrees(cal.pitch(p)) if p else math.nan}
                for p in driver.poll_positions()]

    return ProbeSession(poll=poll, summary=lambda: {"errors_at_start": driver.errors_at_start,
                                                    "device_errors": dict(driver.device_errors)})


PROBE = DeviceProbe("tilt", baud=lambda hw: hw.tilt_baud, open=_probe)
