"""Devantech SRF08 rangers behind a Devantech USB-I2C adapter (docs/devices.md §5): bytes ⇄
values, no I/O.

The adapter (a virtual COM port, 19200 8N2) frames each I²C transfer as a command byte,
the 8-bit device address (bit 0 set to read), 0, 1 or 2 register bytes, a count and,
for a write, the data — all in one go [I2C]: ``55 E0 00 01 51`` writes 0x51 to register 0
of the sonar at 0xE0 (answered by one status byte: 0x00 no acknowledge, non-zero done),
``55 E1 02 02`` reads its registers 2–3 (answered by the 2 bytes). An SRF08 starts a
ranging in cm when 0x51 is written to its register 0 and holds the first echo in
registers 2 (high) and 3 (low) 65 ms later; 0 is no echo; reading register 0 gives its
software revision, and 0xFF while it ranges (it does not answer on I²C then) [SRF].
Addresses are the 8-bit ones (0xE0, 0xE2, … 0xFE; 0 reaches every sonar, for ranging).
How the adapter reads the host's bytes is the emulator's
(:class:`~mssr_drake.hw.srf08.emulator.AdapterCommandStream`).
"""

import math

from mssr_drake.errors import MssrError

# The adapter's commands [I2C "Commands"]
I2C_SGL = 0x53          # one byte, no register (all versions)
I2C_MUL = 0x54          # read several bytes without setting a register (V5 and higher)
I2C_AD1 = 0x55          # 1-byte register address (all versions)
I2C_AD2 = 0x56          # 2-byte register address (V6 and higher)
I2C_USB = 0x5A          # the module's own commands: 5A sub d1 d2
# I2C_USB sub-commands: REVISION answers the adapter's firmware revision (1 byte) [I2C;
# also Devantech-adapter drivers, e.g. airskin's I2C_Master_Devantech "I2C_USB_REVISION"];
# SETPINS / GETPINS answer the I/O pins (1 byte), GETAD the two analogue inputs (4 bytes)
# [I2C "I/O Pins", "Analogue Inputs"].
USB_REVISION, USB_SETPINS, USB_GETPINS, USB_GETAD = 0x01, 0x10, 0x11, 0x12
#: The most data bytes one transfer carries (the adapter's buffer) [I2C].
MAX_DATA = 64

# The SRF08's registers and commands [SRF "Registers", "Commands"]
REG_COMMAND = 0         # write: command; read: software revision
REG_GAIN = 1            # write: maximum analogue gain (0–31); read: light sensor
REG_RANGE = 2           # write: range register; read: 1st echo, high byte (3: low byte)
ECHOES = 17             # echo pairs in registers 2–35
RANGE_IN, RANGE_CM, RANGE_US = 0x50, 0x51, 0x52
ANN_IN, ANN_CM, ANN_US = 0x53, 0x54, 0x55
ADDRESS_SEQUENCE = (0xA0, 0xAA, 0xA5)           # then the new address, four writes to reg 0
BROADCAST = 0x00        # every sonar obeys ranging commands written here
DEFAULT_RANGE_REGISTER = 255                    # power-up value [SRF "Changing the Range"]
DEFAULT_GAIN = 31                               # power-up value [SRF "Analogue Gain"]
#: What a busy sonar (ranging, deaf on I²C) and an absent one read: the bus's pull-ups
#: [SRF "Checking for Completion of Ranging"].
BUSY = 0xFF
RANGE_STEP_M = 0.043    # range register r: max range (r + 1) × 43 mm [SRF]

DEFAULT_ADDRESSES = (0xE0, 0xE2, 0xE4, 0xE6, 0xE8)
#: The USB-I2C adapter's framing: 8 data bits, no parity, two stop bits (8N2) [I2C].
STOPBITS = 2
#: The farthest range an SRF08 reports [m]: 1101 cm with its range register at 255 (the
#: power-on value); anything beyond (0xFFFF, a busy ranger's 0xFF bytes) is not a range.
MAX_RANGE_M = 11.01


class Srf08Error(MssrError, ValueError):
    """A transfer or reply the adapter cannot carry."""


def _check(address: int):
    if not (0xE0 <= address <= 0xFE and address % 2 == 0):
        raise Srf08Error(f"SRF08: address 0x{address:02X} (0xE0–0xFE, even)")


def _byte(value: int, what: str) -> int:
    if not 0 <= value <= 0xFF:
        raise Srf08Error(f"SRF08: {what} {value} is not a byte")
    return value


def write_registers(address: int, register: int, data: bytes) -> bytes:
    """``55 addr reg count data…``: ``data`` into ``register`` on (answer: one status
    byte). ``address`` may be :data:`BROADCAST` (ranging commands only)."""
    if address != BROADCAST:
        _check(address)
    if not 1 <= len(data) <= MAX_DATA:
        raise Srf08Error(f"SRF08: a write carries 1–{MAX_DATA} bytes, not {len(data)}")
    return bytes([I2C_AD1, address, _byte(register, "register"), len(data)]) + bytes(data)


def read_registers(address: int, register: int, count: int) -> bytes:
    """``55 addr+1 reg count``: ``count`` registers from ``register`` (answer: the bytes)."""
    _check(address)
    if not 1 <= count <= MAX_DATA:
        raise Srf08Error(f"SRF08: a read is 1–{MAX_DATA} bytes, not {count}")
    return bytes([I2C_AD1, address | 1, _byte(register, "register"), count])


def start_ranging(address: int, command: int = RANGE_CM) -> bytes:
    return write_registers(address, REG_COMMAND, bytes([command]))


def read_range(address: int) -> bytes:
    return read_registers(address, REG_RANGE, 2)


def read_revision(address: int) -> bytes:
    """Register 0: the software revision (0xFF while ranging, or no sonar) [SRF]."""
    return read_registers(address, REG_COMMAND, 1)


def set_gain_and_range(address: int, gain: int = DEFAULT_GAIN,
                       range_register: int = DEFAULT_RANGE_REGISTER) -> bytes:
    """Registers 1 (maximum gain, 0–31) and 2 (range register) in one write [SRF]."""
    if not 0 <= gain <= 31:
        raise Srf08Error(f"SRF08: gain {gain} (0–31)")
    return write_registers(address, REG_GAIN, bytes([gain, _byte(range_register, "range")]))


def change_address(address: int, new_address: int) -> list[bytes]:
    """The four writes to register 0 that move a sonar to ``new_address``: A0, AA, A5, the
    new address; nothing in between, one sonar on the bus [SRF "Changing the I2C Bus
    Address"]."""
    _check(new_address)
    return [start_ranging(address, b) for b in (*ADDRESS_SEQUENCE, new_address)]


def usb_command(sub: int, d1: int = 0, d2: int = 0) -> bytes:
    """``5A sub d1 d2``: one of the adapter's own commands (always four bytes) [I2C]."""
    return bytes([I2C_USB, _byte(sub, "sub-command"), _byte(d1, "data"), _byte(d2, "data")])


def max_range_m(range_register: int) -> float:
    """The farthest echo a range register lets through: (r + 1) × 43 mm [SRF]."""
    return (range_register + 1) * RANGE_STEP_M


def range_register_for(max_range: float) -> int:
    """The smallest range register whose maximum range reaches ``max_range`` [m]."""
    r = math.ceil(max_range / RANGE_STEP_M - 1e-9) - 1
    if not 0 <= r <= 255:
        raise Srf08Error(f"SRF08: {max_range} m is beyond a range register's reach")
    return r


def decode_range(reply: bytes) -> float:
    """The first echo [m] from registers 2–3, NaN for no echo (0)."""
    if len(reply) != 2:
        raise Srf08Error(f"SRF08: a range is 2 bytes, not {len(reply)}")
    cm = (reply[0] << 8) | reply[1]
    return float("nan") if cm == 0 else cm / 100.0


def encode_range(range_m: float) -> bytes:
    """Registers 2–3 for a range (the emulator's side): whole cm, 0 for none."""
    cm = 0 if range_m != range_m else int(round(range_m * 100))
    if not 0 <= cm <= 0xFFFF:
        raise Srf08Error(f"SRF08: {range_m} m is out of range")
    return bytes([cm >> 8, cm & 0xFF])
