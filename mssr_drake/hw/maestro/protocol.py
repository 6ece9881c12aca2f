"""The Pololu Maestro servo controller's serial protocol (docs/devices.md §2): bytes ⇄
values, no I/O.

Command bytes have bit 7 set, data bytes carry 7 bits each; a 14-bit value goes low 7 bits
first. Every command exists in the compact protocol (``cmd, data…``) and in the Pololu
protocol (``AA, device number, cmd & 7F, data…``), and the Maestro takes both, and the
Mini SSC form ``FF, address, value``, at the same time. With "Enable CRC" set, a CRC-7 byte
ends every packet but a Mini SSC one. Set Target ``84 ch lo hi`` (¼ µs; 0: no pulses),
Get Position ``90 ch`` answered by two bytes, low first; Get Errors ``A1`` answers the
error register (and clears it). The tilt mount's pitch maps linearly onto the servo's
pulse (:class:`ServoCalibration`). How the Maestro reads the host's bytes is the
emulator's (:class:`~mssr_drake.hw.maestro.emulator.CommandParser`).
"""

import dataclasses as dc
import math

from mssr_drake.errors import MssrError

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
