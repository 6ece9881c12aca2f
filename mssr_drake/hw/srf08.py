"""Devantech SRF08 rangers behind a Devantech USB-I2C adapter (docs/devices.md): the codec, no I/O.

The adapter (a virtual COM port, 19200 8N2) frames each I²C transfer as a command byte,
the 8-bit device address (bit 0 set to read), 0, 1 or 2 register bytes, a count and,
for a write, the data — all in one go [I2C]: ``55 E0 00 01 51`` writes 0x51 to register 0
of the sonar at 0xE0 (answered by one status byte: 0x00 no acknowledge, non-zero done),
``55 E1 02 02`` reads its registers 2–3 (answered by the 2 bytes). An SRF08 starts a
ranging in cm when 0x51 is written to its register 0 and holds the first echo in
registers 2 (high) and 3 (low) 65 ms later; 0 is no echo; reading register 0 gives its
software revision, and 0xFF while it ranges (it does not answer on I²C then) [SRF].
Addresses are the 8-bit ones (0xE0, 0xE2, … 0xFE; 0 reaches every sonar, for ranging).
"""

import math
import time

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from mssr_drake.errors import MssrError
from mssr_drake.hw.link import LinkWatch
from mssr_drake.hw.probe import DeviceProbe, ProbeSession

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
#: The longest the adapter takes to answer a transfer [s] [I2C].
ANSWER_TIMEOUT = 0.5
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


# --- the driver and the LeafSystem (host side)

class Srf08RingDriver:
    """The rangers behind one USB-I2C adapter, fired one after another.

    ``step()`` asks the ranger fired one step ago for its echo and fires the next; the
    answers come back in order (2 bytes per read, 1 per write), matched up in ``poll()``.
    While a step's answers are still due, the next step waits (``waited``) rather than send
    more: the answers carry no address, so a late one taken for the next step's would be
    another ranger's range. The adapter answers within :data:`ANSWER_TIMEOUT` [I2C]; past
    it, the answers still due are given up (``timeouts``) and the steps go on (a lost byte
    or a silent adapter never misaligns them for good). The times are the link's (its
    read and write times), so a replay waits where the run did.

    Start-up (after :meth:`request_startup`, which :class:`Srf08Ring` calls; again each
    time the link has failed and come back): the first step writes each ranger's gain and
    range register (``gain``, ``range_register``: the power-up values by default, so that
    what a previous process set does not stay [SRF]) and reads its software revision
    (register 0): ``revisions`` holds them, None where nothing answered (no acknowledge, or
    0xFF: no ranger there, or one still ranging) [SRF, I2C]. A range read as 0xFFFF is a
    ranger still ranging (it does not answer on I²C, the bus reads 0xFF), counted in
    ``busy``, not a range.
    """

    def __init__(self, link, *, addresses=DEFAULT_ADDRESSES, gain: int = DEFAULT_GAIN,
                 range_register: int = DEFAULT_RANGE_REGISTER):
        self.link, self.addresses = link, list(addresses)
        for a in self.addresses:
            _check(a)
        self.gain, self.range_register = gain, range_register
        set_gain_and_range(self.addresses[0], gain, range_register)   # (checks them)
        #: the farthest range the rangers report with this range register [m]
        self.max_range_m = (MAX_RANGE_M if range_register == DEFAULT_RANGE_REGISTER
                            else max_range_m(range_register) + 0.005)
        self.pending = []                  # what each expected answer is: (kind, k)
        self.buffer = bytearray()
        self.next = 0
        self.fired = None                  # the ranger fired last step
        # per ranger, the writes the adapter answered 0x00 (no acknowledge: no ranger there),
        # and the rangers whose last start went so
        self.unanswered = [0] * len(self.addresses)
        self.absent = set()
        self.revisions = [None] * len(self.addresses)
        self.sent_at = float("nan")        # the link clock's time of the last transfers
        self.waited = self.timeouts = self.busy = self.startups = 0
        self._startup = self._starting = False
        self._link_watch = LinkWatch()     # the start-up is due again on a new link

    def request_startup(self) -> None:
        """Set the rangers up and read their revisions at the next step (and after the
        link comes back)."""
        self._startup = self._starting = True

    def step(self) -> None:
        if self.pending:
            due = self.link.read_time - self.sent_at     # (NaN: no clock, give up at once)
            if due < ANSWER_TIMEOUT:
                self.waited += 1
                return
            self.timeouts += 1
        self.pending.clear()
        self.buffer.clear()
        if self._startup and self._link_watch.renewed(self.link):
            self._starting = True
        if self._starting:
            self._send_startup()
            return
        out, expected = b"", []
        if self.fired is not None:
            out += read_range(self.addresses[self.fired])
            expected.append(("r", self.fired))
        k = self.next
        out += start_ranging(self.addresses[k])
        expected.append(("w", k))
        self.fired, self.next = k, (k + 1) % len(self.addresses)
        if self.link.write(out):
            self.pending = expected
            self.sent_at = self.link.write_time

    def _send_startup(self) -> None:
        out, expected = b"", []
        for k, a in enumerate(self.addresses):
            out += set_gain_and_range(a, self.gain, self.range_register) + read_revision(a)
            expected += [("g", k), ("v", k)]
        self.fired = None
        if self.link.write(out):
            self.pending = expected
            self.sent_at = self.link.write_time
            self._starting = False
            self.startups += 1

    def poll(self) -> list[tuple[int, float | None]]:
        """(ranger index, range [m] or NaN) for each echo read since; (index, None) for a
        ranger whose start the adapter did not acknowledge (0x00: no ranger answers)."""
        self.buffer += self.link.read_available()
        out = []
        while self.pending:
            kind, k = self.pending[0]
            size = 2 if kind == "r" else 1
            if len(self.buffer) < size:
                break
            chunk = bytes(self.buffer[:size])
            del self.buffer[:size]
            self.pending.pop(0)
            if kind == "r":
                if k in self.absent:         # (an absent ranger's read is the bus's, not its)
                    continue
                if chunk == bytes([BUSY, BUSY]):
                    self.busy += 1           # still ranging: deaf on I²C [SRF]
                    continue
                out.append((k, decode_range(chunk)))
            elif kind == "v":
                self.revisions[k] = None if chunk[0] == BUSY else chunk[0]
            elif kind == "g":
                if chunk == b"\x00":
                    self.absent.add(k)
            elif chunk == b"\x00":           # the start was not acknowledged: no ranger
                self.unanswered[k] += 1
                self.absent.add(k)
                out.append((k, None))
            else:
                self.absent.discard(k)
        return out


class Srf08Ring(LeafSystem):
    """The ultrasonic ring on its adapter, behind the simulated ring's ports.

    .. pydrake_system::

        name: Srf08Ring
        output_ports:
        - ranges
        - times
        - age

    Every ``ranging_period`` (65 ms: the SRF08's) the next ranger is fired and the
    previous one read: ``ranges`` [m] (NaN: no echo) and ``times`` (when each was
    read) in the order of ``addresses``, as :class:`~mssr_drake.systems.station.sonar.SonarRing`;
    ``age`` [s], how old the newest of them is (inf before the first), as every device's.
    At construction it asks the driver for its start-up (``startup=False``: not): the
    rangers' gain and range register are set and their revisions read (``revisions`` in
    :meth:`counters`). A range beyond the driver's ``max_range_m`` (:data:`MAX_RANGE_M` at
    the power-up range register) is no reading: that ranger keeps its last one, and it is
    counted in ``implausible``; a ranger read while still ranging, in ``busy``. A ranger
    that does not acknowledge its start (the adapter's 0x00: nothing at that address)
    reads NaN from then on until it answers, and its unacknowledged starts are counted in
    ``missing`` (by address).
    """

    def __init__(self, *, driver: Srf08RingDriver, ranging_period: float = 0.065,
                 startup: bool = True):
        LeafSystem.__init__(self)
        self.driver = driver
        if startup and hasattr(driver, "request_startup"):   # (a scripted driver has none)
            driver.request_startup()
        self.implausible = 0
        n = len(driver.addresses)
        self._state = self.DeclareDiscreteState(np.full(2 * n, np.nan))
        ticket = {self.discrete_state_ticket(self._state)}
        self.DeclareVectorOutputPort("ranges", BasicVector(n), lambda c, o: o.SetFromVector(
            c.get_discrete_state(self._state).value()[:n]), prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("times", BasicVector(n), lambda c, o: o.SetFromVector(
            c.get_discrete_state(self._state).value()[n:]), prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("age", BasicVector(1), self._calc_age,
                                     prerequisites_of_calc={*ticket, self.time_ticket()})
        self.DeclarePeriodicPublishEvent(ranging_period, 0.0, lambda c: self.driver.step())
        self.DeclarePeriodicDiscreteUpdateEvent(ranging_period, ranging_period / 2,
                                                self._update)

    def _calc_age(self, context, out):
        n = len(self.driver.addresses)
        times = context.get_discrete_state(self._state).value()[n:]
        read = times[np.isfinite(times)]
        out.SetAtIndex(0, context.get_time() - read.max() if read.size else math.inf)

    def counters(self) -> dict:
        d = self.driver
        return {"implausible": self.implausible, "waited": d.waited, "timeouts": d.timeouts,
                "busy": getattr(d, "busy", 0), "startups": getattr(d, "startups", 0),
                "revisions": {f"0x{a:02X}": r for a, r in zip(d.addresses,
                                                               getattr(d, "revisions", []))},
                "missing": {f"0x{a:02X}": n for a, n in zip(self.driver.addresses,
                                                             self.driver.unanswered) if n}}

    def _update(self, context, discrete_state):
        n = len(self.driver.addresses)
        state = context.get_discrete_state(self._state).value().copy()
        for k, r in self.driver.poll():
            if r is None:                    # no ranger there: no range, and no stale one
                state[k] = np.nan
                continue
            if r > getattr(self.driver, "max_range_m", MAX_RANGE_M):
                self.implausible += 1
                continue
            state[k], state[n + k] = r, context.get_time()
        discrete_state.get_mutable_vector(self._state).SetFromVector(state)


# --- mssr hw probe

def _probe(link, now) -> ProbeSession:
    driver = Srf08RingDriver(link)
    driver.request_startup()

    def poll():
        driver.step()
        time.sleep(0.07)                 # a ranging takes up to 65 ms
        return [{"t": now(), "ranger": k, "range_m": r} for k, r in driver.poll()]

    return ProbeSession(poll=poll, summary=lambda: {
        "addresses": [f"0x{a:02X}" for a in driver.addresses],
        "revisions": {f"0x{a:02X}": r for a, r in zip(driver.addresses, driver.revisions)},
        "busy": driver.busy, "missing": {f"0x{a:02X}": n for a, n in zip(
            driver.addresses, driver.unanswered) if n}})


PROBE = DeviceProbe("sonar", baud=lambda hw: hw.sonar_baud, open=_probe, stopbits=STOPBITS)
