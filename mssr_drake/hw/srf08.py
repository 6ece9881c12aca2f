"""Devantech SRF08 rangers behind a Devantech USB-I2C adapter (DEVICES.md): the codec, no I/O.

The adapter frames an I²C transfer as ``0x55, address (+R/W bit), register,
count, data…``: a write is answered by one byte (non-zero: done), a read by the
``count`` bytes. An SRF08 starts a ranging in cm when 0x51 is written to its
register 0 and holds the first echo in registers 2 (high) and 3 (low) about
65 ms later; 0 is no echo. Addresses are the 8-bit ones (0xE0, 0xE2, … 0xFE).
"""

I2C_AD1 = 0x55
RANGE_CM = 0x51
DEFAULT_ADDRESSES = (0xE0, 0xE2, 0xE4, 0xE6, 0xE8)


class Srf08Error(ValueError):
    """A transfer or reply the adapter cannot carry."""


def _check(address: int):
    if not (0xE0 <= address <= 0xFE and address % 2 == 0):
        raise Srf08Error(f"SRF08: address 0x{address:02X} (0xE0–0xFE, even)")


def start_ranging(address: int) -> bytes:
    _check(address)
    return bytes([I2C_AD1, address, 0x00, 0x01, RANGE_CM])


def read_range(address: int) -> bytes:
    _check(address)
    return bytes([I2C_AD1, address | 1, 0x02, 0x02])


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


class AdapterCommandStream:
    """The adapter's side: the host's transfers. ``feed`` returns ("write", address,
    register, data) and ("read", address, register, count) tuples; bytes that start none
    are skipped and counted."""

    def __init__(self):
        self.buffer = bytearray()
        self.skipped = 0

    def feed(self, data: bytes) -> list[tuple]:
        self.buffer += data
        out = []
        while self.buffer:
            if self.buffer[0] != I2C_AD1:
                self.skipped += 1
                del self.buffer[0]
                continue
            if len(self.buffer) < 4:
                break
            address, register, count = self.buffer[1], self.buffer[2], self.buffer[3]
            if address & 1:
                out.append(("read", address & 0xFE, register, count))
                del self.buffer[:4]
                continue
            if len(self.buffer) < 4 + count:
                break
            out.append(("write", address, register, bytes(self.buffer[4:4 + count])))
            del self.buffer[:4 + count]
        return out
