"""Devantech SRF08 rangers behind a Devantech USB-I2C adapter (docs/devices.md): the codec, no I/O.

The adapter frames an I²C transfer as ``0x55, address (+R/W bit), register,
count, data…``: a write is answered by one byte (non-zero: done), a read by the
``count`` bytes. An SRF08 starts a ranging in cm when 0x51 is written to its
register 0 and holds the first echo in registers 2 (high) and 3 (low) about
65 ms later; 0 is no echo. Addresses are the 8-bit ones (0xE0, 0xE2, … 0xFE).
"""

import time

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from mssr_drake.errors import MssrError
from mssr_drake.hw.probe import DeviceProbe, ProbeSession

I2C_AD1 = 0x55
RANGE_CM = 0x51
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
    """

    def __init__(self, link, *, addresses=DEFAULT_ADDRESSES):
        self.link, self.addresses = link, list(addresses)
        self.pending = []                  # what each expected answer is: ("w" or "r", k)
        self.buffer = bytearray()
        self.next = 0
        self.fired = None                  # the ranger fired last step
        # per ranger, the writes the adapter answered 0x00 (no acknowledge: no ranger there),
        # and the rangers whose last start went so
        self.unanswered = [0] * len(self.addresses)
        self.absent = set()
        self.sent_at = float("nan")        # the link clock's time of the last transfers
        self.waited = self.timeouts = 0

    def step(self) -> None:
        if self.pending:
            due = self.link.read_time - self.sent_at     # (NaN: no clock, give up at once)
            if due < ANSWER_TIMEOUT:
                self.waited += 1
                return
            self.timeouts += 1
        self.pending.clear()
        self.buffer.clear()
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

    def poll(self) -> list[tuple[int, float | None]]:
        """(ranger index, range [m] or NaN) for each echo read since; (index, None) for a
        ranger whose start the adapter did not acknowledge (0x00: no ranger answers)."""
        self.buffer += self.link.read_available()
        out = []
        while self.pending:
            kind = self.pending[0]
            size = 2 if kind[0] == "r" else 1
            if len(self.buffer) < size:
                break
            chunk = bytes(self.buffer[:size])
            del self.buffer[:size]
            self.pending.pop(0)
            k = kind[1]
            if kind[0] == "r":
                if k not in self.absent:     # (an absent ranger's read is the bus's, not its)
                    out.append((k, decode_range(chunk)))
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

    Every ``ranging_period`` (65 ms: the SRF08's) the next ranger is fired and the
    previous one read: ``ranges`` [m] (NaN: no echo) and ``times`` (when each was
    read) in the order of ``addresses``, as :class:`~mssr_drake.systems.station.sonar.SonarRing`.
    A range beyond :data:`MAX_RANGE_M` is no reading: that ranger keeps its last one, and
    it is counted in ``implausible``. A ranger that does not acknowledge its start (the
    adapter's 0x00: nothing at that address) reads NaN from then on until it answers, and
    its unacknowledged starts are counted in ``missing`` (by address).
    """

    def __init__(self, *, driver: Srf08RingDriver, ranging_period: float = 0.065):
        LeafSystem.__init__(self)
        self.driver = driver
        self.implausible = 0
        n = len(driver.addresses)
        self._state = self.DeclareDiscreteState(np.full(2 * n, np.nan))
        ticket = {self.discrete_state_ticket(self._state)}
        self.DeclareVectorOutputPort("ranges", BasicVector(n), lambda c, o: o.SetFromVector(
            c.get_discrete_state(self._state).value()[:n]), prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("times", BasicVector(n), lambda c, o: o.SetFromVector(
            c.get_discrete_state(self._state).value()[n:]), prerequisites_of_calc=ticket)
        self.DeclarePeriodicPublishEvent(ranging_period, 0.0, lambda c: self.driver.step())
        self.DeclarePeriodicDiscreteUpdateEvent(ranging_period, ranging_period / 2,
                                                self._update)

    def counters(self) -> dict:
        return {"implausible": self.implausible, "waited": self.driver.waited,
                "timeouts": self.driver.timeouts,
                "missing": {f"0x{a:02X}": n for a, n in zip(self.driver.addresses,
                                                             self.driver.unanswered) if n}}

    def _update(self, context, discrete_state):
        n = len(self.driver.addresses)
        state = context.get_discrete_state(self._state).value().copy()
        for k, r in self.driver.poll():
            if r is None:                    # no ranger there: no range, and no stale one
                state[k] = np.nan
                continue
            if r > MAX_RANGE_M:
                self.implausible += 1
                continue
            state[k], state[n + k] = r, context.get_time()
        discrete_state.get_mutable_vector(self._state).SetFromVector(state)


# --- mssr hw probe

def _probe(link, now) -> ProbeSession:
    driver = Srf08RingDriver(link)

    def poll():
        driver.step()
        time.sleep(0.07)                 # a ranging takes up to 65 ms
        return [{"t": now(), "ranger": k, "range_m": r} for k, r in driver.poll()]

    return ProbeSession(poll=poll,
                        summary=lambda: {"addresses": [f"0x{a:02X}" for a in driver.addresses]})


PROBE = DeviceProbe("sonar", baud=lambda hw: hw.sonar_baud, open=_probe, stopbits=STOPBITS)
