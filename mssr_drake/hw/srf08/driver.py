"""The SRF08 ring's driver (docs/devices.md §5): the rangers behind one USB-I2C adapter,
fired one after another over a serial link, their answers matched in order and given up
after the adapter's time-out on the link's clock, and the ``PROBE`` that ``mssr hw probe``
reads it by.
"""

import time

from mssr_drake.hw.link import LinkWatch
from mssr_drake.hw.probe import DeviceProbe, ProbeSession
from mssr_drake.hw.srf08.protocol import (
    BUSY,
    DEFAULT_ADDRESSES,
    DEFAULT_GAIN,
    DEFAULT_RANGE_REGISTER,
    MAX_RANGE_M,
    STOPBITS,
    _check,
    decode_range,
    max_range_m,
    read_range,
    read_revision,
    set_gain_and_range,
    start_ranging,
)

#: The longest the adapter takes to answer a transfer [s] [I2C].
ANSWER_TIMEOUT = 0.5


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

    A port that sends back what it is sent (a loopback, or a wire to the wrong device) would
    have its echo read as ranges: a step's answers that begin with the step's own bytes are
    that echo, dropped and counted in ``echoes`` (no answer of the adapter begins with its
    command byte 0x55 [I2C]: an acknowledge is 0 or 1, a range's high byte at most 0x2B).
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
        self.waited = self.timeouts = self.busy = self.startups = self.echoes = 0
        self.sent = b""                    # the last step's bytes, until its answers came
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
            self.pending, self.sent = expected, out
            self.sent_at = self.link.write_time

    def _send_startup(self) -> None:
        out, expected = b"", []
        for k, a in enumerate(self.addresses):
            out += set_gain_and_range(a, self.gain, self.range_register) + read_revision(a)
            expected += [("g", k), ("v", k)]
        self.fired = None
        if self.link.write(out):
            self.pending, self.sent = expected, out
            self.sent_at = self.link.write_time
            self._starting = False
            self.startups += 1

    def poll(self) -> list[tuple[int, float | None]]:
        """(ranger index, range [m] or NaN) for each echo read since; (index, None) for a
        ranger whose start the adapter did not acknowledge (0x00: no ranger answers)."""
        self.buffer += self.link.read_available()
        out = []
        if self.sent and self.pending:
            head = bytes(self.buffer[:len(self.sent)])
            if not self.sent.startswith(head):
                self.sent = b""              # (an answer: not the echo)
            elif len(head) == len(self.sent):
                del self.buffer[:len(self.sent)]
                self.echoes += 1             # the port sent the step back: not answers
                self.sent = b""
                self.pending.clear()
                return out
            else:
                return out                   # (the echo's rest, or the answers, to come)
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


# --- mssr hw probe

def _probe(link, now) -> ProbeSession:
    driver = Srf08RingDriver(link)
    driver.request_startup()

    def poll():
        driver.step()
        time.sleep(0.07)                 # a ranging takes up to 65 ms
        return [{"t": now(), "ranger": k, "range_m": r} for k, r in driver.poll()]

    return ProbeSession(poll=poll, summary=lambda: {
        **({"not_the_device": "the port sends back what it is sent (a loopback, or a wire to "
                              "another device), not the USB-I2C adapter's answers"}
           if driver.echoes else {}),
        "echoes": driver.echoes,
        "addresses": [f"0x{a:02X}" for a in driver.addresses],
        "revisions": {f"0x{a:02X}": r for a, r in zip(driver.addresses, driver.revisions)},
        "busy": driver.busy, "missing": {f"0x{a:02X}": n for a, n in zip(
            driver.addresses, driver.unanswered) if n}})


PROBE = DeviceProbe("sonar", baud=lambda hw: hw.sonar_baud, open=_probe, stopbits=STOPBITS)
