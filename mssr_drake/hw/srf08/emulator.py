"""The USB-I2C adapter with SRF08 rangers behind it, on a pseudo-terminal (docs/devices.md).

The adapter [I2C]: I2C_SGL ``53`` (one byte, no register), I2C_MUL ``54`` (a read from
the current register), I2C_AD1 ``55`` and I2C_AD2 ``56`` (1- and 2-byte register
addresses), and I2C_USB ``5A`` (REVISION answers ``adapter_revision``; SETPINS / GETPINS
the I/O pins' byte; GETAD four bytes, the two analogue inputs, high byte first; other
sub-commands are not answered). A write is answered by one status byte — 0x01 when the
device acknowledged, 0x00 when not (no device at that address, or a sonar still ranging:
it does not answer on I²C then); a read by its bytes, 0xFF where nothing answers (the
bus's pull-ups: what the adapter returns then is not in its documents). A command must
come in one go: one left incomplete for ``gap`` seconds is dropped
(:class:`AdapterCommandStream` reads the host's bytes so).

Each SRF08 on the bus [SRF]: register 0 reads its software revision (``revision``),
register 1 the light sensor (``light(address)``, taken at each ranging), registers 2–35
the 17 echoes (high byte first; 0 = none), from ``range_m(address)`` (one range [m] or a
sequence of echoes; NaN or beyond the range register's reach: none). Writes go to
registers 0 (commands), 1 (maximum gain) and 2 (range register: max range (r + 1) × 43 mm,
and the ranging's length, ``ranging_time`` × (r + 1) / 256); others are ignored. The
register pointer steps on after each byte, as on any I²C register device. Commands:
0x50 / 0x51 / 0x52 range in inches / cm / µs; 0x53–0x55 ANN mode (registers 4–35: 32 slots
of 2048 µs, 1 where an echo falls, the nearest echo in 2–3); A0, AA, A5, new address (four
writes to register 0, nothing in between) moves the sonar. Address 0 reaches every sonar,
for ranging commands. Power-up: range register 255, gain 31.

``present``: the addresses with a sonar (default: a sonar answers at any address 0xE0 …
0xFE).
"""

import math
import time

from mssr_drake.hw.emulators.pty import PtyDevice
from mssr_drake.hw.srf08 import protocol as srf08
from mssr_drake.hw.srf08.protocol import I2C_AD1, I2C_AD2, I2C_MUL, I2C_SGL, I2C_USB, MAX_DATA

#: The SRF08 software revision the emulated sonars report (a choice: the revision of a
#: real unit depends on its firmware).
REVISION = 10
#: The USB-I2C firmware revision it reports (a choice, as above).
ADAPTER_REVISION = 7
#: The speed of sound the echo times are taken at [m/s].
SPEED_OF_SOUND = 343.0
#: The ANN mode's time slot [s] (≈ 352 mm of range) [SRF "ANN Mode"].
ANN_SLOT = 2048e-6
_RANGING = (srf08.RANGE_IN, srf08.RANGE_CM, srf08.RANGE_US,
            srf08.ANN_IN, srf08.ANN_CM, srf08.ANN_US)


# --- the adapter's side: the host's commands

class AdapterCommandStream:
    """The adapter's side: the host's commands, as tuples —

    - ``("write", address, register, data)`` and ``("read", address, register, count)``,
      ``register`` an int (I2C_AD1), a (high, low) pair (I2C_AD2) or None (I2C_SGL, whose
      write carries one data byte and read one; I2C_MUL, a read);
    - ``("usb", sub, d1, d2)`` (I2C_USB).

    Bytes that start no command are skipped (``skipped``); a command asking for more than
    :data:`MAX_DATA` bytes is dropped (``refused``). The adapter takes a command only in one
    go: given ``now`` [s], a command left incomplete for longer than ``gap`` is dropped
    (``dropped``) and the adapter looks for the next [I2C] (the gap's length is not in the
    documents: ``gap`` is a choice)."""

    def __init__(self, *, gap: float = 0.1):
        self.buffer = bytearray()
        self.skipped = self.refused = self.dropped = 0
        self.gap = gap
        self._since = None

    def feed(self, data: bytes, now: float | None = None) -> list[tuple]:
        if now is not None and self.buffer and self._since is not None \
                and now - self._since > self.gap:
            self.dropped += 1
            self.buffer.clear()
        self.buffer += data
        out = []
        while self.buffer:
            n = self._parse(out)
            if n is None:
                break
            del self.buffer[:n]
        if not self.buffer:
            self._since = None
        elif data:                      # (the gap runs from the last bytes that came)
            self._since = now
        return out

    def _parse(self, out) -> int | None:
        """Bytes used by the command at the buffer's head (appended to ``out``), or None
        while it is incomplete."""
        b = self.buffer
        cmd = b[0]
        heads = {I2C_SGL: 2, I2C_MUL: 3, I2C_AD1: 4, I2C_AD2: 5, I2C_USB: 4}
        if cmd not in heads:
            self.skipped += 1
            return 1
        if len(b) < heads[cmd]:
            return None
        if cmd == I2C_USB:
            out.append(("usb", b[1], b[2], b[3]))
            return 4
        address = b[1]
        reading = bool(address & 1)
        if cmd == I2C_SGL:
            if reading:
                out.append(("read", address & 0xFE, None, 1))
                return 2
            if len(b) < 3:
                return None
            out.append(("write", address, None, bytes(b[2:3])))
            return 3
        if cmd == I2C_MUL:
            count = b[2]
            if not 1 <= count <= MAX_DATA:
                self.refused += 1
                return 3
            out.append(("read", address & 0xFE, None, count))
            return 3
        head = heads[cmd]
        register = b[2] if cmd == I2C_AD1 else (b[2], b[3])
        count = b[head - 1]
        if not 1 <= count <= MAX_DATA:
            self.refused += 1
            return head
        if reading:
            out.append(("read", address & 0xFE, register, count))
            return head
        if len(b) < head + count:
            return None
        out.append(("write", address, register, bytes(b[head:head + count])))
        return head + count


# --- the rangers and the adapter

class Sonar:
    """One SRF08's registers and state."""

    def __init__(self, address: int):
        self.address = address
        self.range_register = srf08.DEFAULT_RANGE_REGISTER
        self.gain = srf08.DEFAULT_GAIN
        self.registers = bytearray(36)
        self.pointer = 0
        self.busy_until = -math.inf
        self.pending = None               # (command) of the ranging under way
        self.sequence = 0                 # how far through A0, AA, A5 it is
        self.rangings = 0


class Srf08Emulator(PtyDevice):
    def __init__(self, *, range_m=lambda address: 1.0, ranging_time: float = 0.065,
                 present=None, light=lambda address: 0x80, revision: int = REVISION,
                 adapter_revision: int = ADAPTER_REVISION, gap: float = 0.1):
        super().__init__()
        self.range_m, self.light, self.ranging_time = range_m, light, ranging_time
        self.revision, self.adapter_revision = revision, adapter_revision
        self.any_address = present is None
        self.sonars = {} if present is None else {a: Sonar(a) for a in present}
        self.commands = AdapterCommandStream(gap=gap)
        self.pins = 0x0F                  # I/O3, I/O2, Input1 high; the red LED on
        self.analogue = (0x03FF, 0x03FF)  # I/O2, I/O3 pulled high (10-bit values)
        self.rangings = 0
        self.address_changes = 0

    @property
    def present(self):
        return None if self.any_address else set(self.sonars)

    def _sonar(self, address: int) -> Sonar | None:
        if address not in self.sonars and self.any_address \
                and 0xE0 <= address <= 0xFE and address % 2 == 0:
            self.sonars[address] = Sonar(address)
        return self.sonars.get(address)

    # --- the adapter

    def on_bytes(self, data: bytes) -> None:
        now = time.monotonic()
        self._finish(now)
        for cmd in self.commands.feed(data, now):
            if cmd[0] == "usb":
                answer = self._usb(*cmd[1:])
                if answer:
                    self.send(answer)
                continue
            kind, address, register, payload = cmd
            written = b"" if register is None else (
                bytes([register]) if isinstance(register, int) else bytes(register))
            if kind == "write":
                acked, _ = self.transfer(address, written + payload, 0, now)
                self.send(b"\x01" if acked else b"\x00")
            else:
                _, data_read = self.transfer(address, written, payload, now)
                self.send(data_read)

    def _usb(self, sub: int, d1: int, d2: int) -> bytes:
        if sub == srf08.USB_REVISION:
            return bytes([self.adapter_revision])
        if sub == srf08.USB_SETPINS:
            self.pins = d1 & 0x0F
            return bytes([self.pins])
        if sub == srf08.USB_GETPINS:
            return bytes([self.pins])
        if sub == srf08.USB_GETAD:
            a, b = self.analogue
            return bytes([a >> 8, a & 0xFF, b >> 8, b & 0xFF])
        return b""                        # (not documented here: no answer)

    # --- the I²C bus

    def transfer(self, address: int, written: bytes, count: int, now: float):
        """One I²C transfer: ``written`` bytes (register pointer first), then ``count``
        read. (acknowledged, the bytes read)."""
        if address == srf08.BROADCAST:
            acked = False
            for sonar in list(self.sonars.values()):
                if now >= sonar.busy_until:
                    acked = True
                    if len(written) >= 2 and written[0] == srf08.REG_COMMAND \
                            and written[1] in _RANGING:
                        self._start(sonar, written[1], now)
            return acked, bytes([srf08.BUSY]) * count
        sonar = self._sonar(address)
        if sonar is None or now < sonar.busy_until:          # nothing answers
            return False, bytes([srf08.BUSY]) * count
        if written:
            sonar.pointer = written[0]
            if len(written) == 1 or written[0] != srf08.REG_COMMAND:
                sonar.sequence = 0       # (anything but a command breaks the sequence)
            for b in written[1:]:
                self._write(sonar, sonar.pointer, b, now)
                sonar.pointer += 1
        elif count:
            sonar.sequence = 0
        out = bytearray()
        for _ in range(count):
            out.append(self._read(sonar, sonar.pointer))
            sonar.pointer += 1
        return True, bytes(out)

    def _read(self, sonar: Sonar, register: int) -> int:
        if register == srf08.REG_COMMAND:
            return self.revision
        return sonar.registers[register] if register < len(sonar.registers) else 0

    def _write(self, sonar: Sonar, register: int, value: int, now: float) -> None:
        if register == srf08.REG_GAIN:
            sonar.gain = value & 0x1F
        elif register == srf08.REG_RANGE:
            sonar.range_register = value
        elif register == srf08.REG_COMMAND:
            self._command(sonar, value, now)

    def _command(self, sonar: Sonar, value: int, now: float) -> None:
        if sonar.sequence < 3 and value == srf08.ADDRESS_SEQUENCE[sonar.sequence]:
            sonar.sequence += 1
            return
        if sonar.sequence == 3 and 0xE0 <= value <= 0xFE and value % 2 == 0:
            sonar.sequence = 0
            if value != sonar.address and value not in self.sonars:
                del self.sonars[sonar.address]
                sonar.address = value
                self.sonars[value] = sonar
                self.address_changes += 1
            return
        sonar.sequence = 0
        if value in _RANGING:
            self._start(sonar, value, now)

    # --- ranging

    def _start(self, sonar: Sonar, command: int, now: float) -> None:
        sonar.registers[1:] = bytes(35)                # each ranging clears the echoes
        sonar.pending = command
        sonar.busy_until = now + self.ranging_time * (sonar.range_register + 1) / 256
        sonar.rangings += 1
        self.rangings += 1
        if self.ranging_time <= 0:
            self._finish(now)

    def _finish(self, now: float) -> None:
        for sonar in self.sonars.values():
            if sonar.pending is not None and now >= sonar.busy_until:
                self._results(sonar, sonar.pending)
                sonar.pending = None

    def _echoes(self, sonar: Sonar) -> list[float]:
        value = self.range_m(sonar.address)
        values = [value] if isinstance(value, (int, float)) else list(value)
        reach = srf08.max_range_m(sonar.range_register)
        return sorted(v for v in values if v == v and 0 < v <= reach)

    def _results(self, sonar: Sonar, command: int) -> None:
        echoes = self._echoes(sonar)
        sonar.registers[1] = int(self.light(sonar.address)) & 0xFF
        unit = (command - srf08.RANGE_IN) % 3           # 0 in, 1 cm, 2 µs

        def word(m):
            v = (m / 0.0254, m * 100.0, 2.0 * m / SPEED_OF_SOUND * 1e6)[unit]
            return min(int(round(v)), 0xFFFF)

        if command in (srf08.ANN_IN, srf08.ANN_CM, srf08.ANN_US):
            if echoes:
                sonar.registers[2:4] = word(echoes[0]).to_bytes(2, "big")
            for m in echoes:
                slot = int(2.0 * m / SPEED_OF_SOUND / ANN_SLOT)
                if slot < 32:
                    sonar.registers[4 + slot] = 1
            return
        for i, m in enumerate(echoes[:srf08.ECHOES]):
            sonar.registers[2 + 2 * i:4 + 2 * i] = word(m).to_bytes(2, "big")

    def on_tick(self) -> None:
        now = time.monotonic()
        self._finish(now)
        # (a command left incomplete is dropped after the gap, even if nothing follows)
        self.commands.feed(b"", now)
