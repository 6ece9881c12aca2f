"""The HMR3000's side on a pseudo-terminal, from its factory defaults (docs/devices.md).

Power-on as shipped: 19200 baud, Run mode, **no output sentences** (every rate 0)
[HMR defaults table]: it says nothing until a rate is set or it is queried. Input:

- ``#BAx=I*hh`` sets a sentence's rate (x = A HDG, B HDT, C XDR, D HPR, E RCD, F CCD;
  ``#BB0=I`` the ASCII display), I an index into :data:`~mssr_drake.hw.hmr3000.RATES_PER_MINUTE`;
  ``#BAx?*hh`` is answered ``#I*hh``; ``#BA4H=nT*hh`` stores the baud rate, active after
  :meth:`Hmr3000Emulator.power_cycle` (the guide's Force Reset or a power-up), and
  ``#BA4H?`` answers n [HMR §4.4]. The rates are kept in EEPROM: a power cycle keeps them.
- ``$TNHCQ,HDG*27``, ``$TNHCQ,HDT*34``, ``$TNHCQ,XDR*22``, ``$PTNT,HPR*78``, ``$PTNT,RCD*67``,
  ``$PTNT,CCD*76`` are answered by one sentence of that kind [HMR §3.9].
- A line with a bad checksum, an unknown parameter or an index out of range is ignored:
  what the compass answers is not in the guide.

Output [HMR §3.10]: HDG with null deviation/variation fields until programmed
(``deviation_deg``, ``variation_deg``); HDT null while no variation is programmed; HPR
with status letters (``magnetic_status``, ``pitch_status``, ``roll_status``: an alarm L/P
nulls the heading and the alarmed field, a warning M/O keeps them); XDR with all six
transducers; the ASCII display (``----`` in an alarm). RCD and CCD's fields are not in the
documents we have: they carry the three magnetometer counts (this emulator's own layout).
Answers to input go out before the periodic sentences [HMR §3.8].

``heading_deg()`` is the heading the compass reports in HPR (corrected, true), e.g. from
the simulated plant; the sensor's magnetic heading is that minus the programmed deviation
and variation. ``rates`` (sentence → sentences per minute) or ``rate_hz`` (HPR at the
nearest rate) start it configured, as a previous process may have left it. ``silent``
makes it say nothing at all (a fault). While the host's tty is set to another rate than
the compass's, it hears nothing and is not understood.
"""

import math
import time

from mssr_drake.hw.emulators.pty import PtyDevice
from mssr_drake.hw.hmr3000 import protocol as hmr3000
from mssr_drake.hw.lines import LineStream

#: The parameter letter of each output's rate command (the inverse of RATE_PARAMETERS).
_SENTENCE_OF = {p: s for s, p in hmr3000.RATE_PARAMETERS.items()}
_BAUD_OF = {n: b for b, n in hmr3000.BAUD_INDEX.items()}
#: The earth's field as the sensor sees it [mGauss] (a mid-latitude field: a choice).
_FIELD_H, _FIELD_Z = 200.0, 450.0
#: Magnetometer counts per mGauss in RCD/CCD (this emulator's own scale).
_COUNTS_PER_MGAUSS = 10.0


class Hmr3000Emulator(PtyDevice):
    def __init__(self, *, heading_deg=lambda: 0.0, pitch_deg=lambda: 0.0,
                 roll_deg=lambda: 0.0, rates=None, rate_hz: float | None = None,
                 deviation_deg=None, variation_deg=None):
        super().__init__()
        self.heading_deg, self.pitch_deg, self.roll_deg = heading_deg, pitch_deg, roll_deg
        self.rate_offset = 0
        self.deviation_deg, self.variation_deg = deviation_deg, variation_deg
        # EEPROM: the rate index of each output (factory: all 0), the stored baud index
        self.rate = {s: 0 for s in hmr3000.RATE_PARAMETERS}
        if rate_hz is not None:
            rates = {"HPR": hmr3000.nearest_rate(60.0 * rate_hz), **(rates or {})}
        for sentence, per_minute in (rates or {}).items():
            self.rate[sentence] = hmr3000.rate_index(per_minute)
        self.stored_baud = hmr3000.BAUD_INDEX[19200]
        self.baud = 19200                 # the active rate
        self.magnetic_status = self.pitch_status = self.roll_status = "N"
        self.silent = False
        self.lines = LineStream(terminator=b"\n", max_length=hmr3000.MAX_LINE)
        self.next_time = {}               # sentence -> when it is next due
        self.sent = 0                     # periodic sentences sent
        self.answered = 0                 # queries and '#' questions answered
        self.ignored = 0                  # input lines not understood

    # --- state

    def power_cycle(self) -> None:
        """A power-up (or Force Reset): the stored baud rate becomes active; the rates,
        kept in EEPROM, stay."""
        self.baud = _BAUD_OF[self.stored_baud]
        self.next_time.clear()

    def _hears_host(self) -> bool:
        baud = self.host_baud()
        return baud is None or baud == self.baud

    # --- what it measures

    def _magnetic_heading(self, true_heading: float) -> float:
        return true_heading - (self.deviation_deg or 0.0) - (self.variation_deg or 0.0)

    def _alarmed(self) -> bool:
        return any(s in hmr3000.ALARMS for s in (self.magnetic_status, self.pitch_status,
                                                  self.roll_status))

    def sentence(self, name: str) -> bytes:
        """One sentence of ``name`` (HDG, HDT, XDR, HPR, RCD, CCD, ASCII) now."""
        h, p, r = self.heading_deg(), self.pitch_deg(), self.roll_deg()
        alarmed = self._alarmed()
        heading = None if alarmed else h
        if name == "HPR":
            status = self.magnetic_status + self.pitch_status + self.roll_status
            return hmr3000.thpr_sentence(
                heading, None if self.pitch_status in hmr3000.ALARMS else p,
                None if self.roll_status in hmr3000.ALARMS else r, status)
        if name == "HDT":            # null while no variation is programmed [HMR §3.10]
            return hmr3000.heading_sentence(None if self.variation_deg is None else heading)
        if name == "HDG":
            return hmr3000.hdg_sentence(None if alarmed else self._magnetic_heading(h),
                                        self.deviation_deg, self.variation_deg)
        if name == "XDR":
            return hmr3000.xdr_sentence(p, r, self._field(h))
        if name == "ASCII":
            return hmr3000.ascii_heading(heading)
        counts = [int(round(_COUNTS_PER_MGAUSS * v)) for v in self._field(h)]
        return hmr3000.encode_sentence(["PTNT" + name, *counts])

    def _field(self, true_heading: float):
        m = math.radians(self._magnetic_heading(true_heading))
        return (_FIELD_H * math.cos(m), -_FIELD_H * math.sin(m), _FIELD_Z)

    # --- input

    def on_bytes(self, data: bytes) -> None:
        if not self._hears_host():
            return
        for line in self.lines.feed(data):
            answer = self._answer(line)
            if answer is None:
                self.ignored += 1
            elif answer:
                self.answered += 1
                if not self.silent:
                    self.send(answer)

    def _answer(self, line: bytes) -> bytes | None:
        """The answer to one input line (b"": understood, nothing to say; None: not
        understood)."""
        try:
            if line.startswith(b"#"):
                return self._command(hmr3000.decode_command(line))
            fields = hmr3000.decode_sentence(line)
        except hmr3000.NmeaError:
            return None
        for name, query in hmr3000.QUERY_FIELDS.items():
            if tuple(fields) == query:
                return self.sentence(name)
        return None

    def _command(self, body: str) -> bytes | None:
        if body == hmr3000.BAUD_PARAMETER + "?":
            return hmr3000.encode_command(str(self.stored_baud))
        if body.startswith(hmr3000.BAUD_PARAMETER + "=") and body.endswith("T"):
            value = body[len(hmr3000.BAUD_PARAMETER) + 1:-1]
            if value.isdigit() and int(value) in _BAUD_OF:
                self.stored_baud = int(value)          # active after a reset [HMR §4.4]
                return b""
            return None
        parameter, op, value = body[:3], body[3:4], body[4:]
        if parameter not in _SENTENCE_OF:
            return None
        sentence = _SENTENCE_OF[parameter]
        if op == "?" and value == "":
            return hmr3000.encode_command(str(self.rate[sentence]))
        if op == "=" and value.isdigit() and int(value) < len(hmr3000.RATES_PER_MINUTE):
            # (rate_offset: a compass whose index table is not the one assumed, for tests)
            self.rate[sentence] = min(int(value) + self.rate_offset,
                                      len(hmr3000.RATES_PER_MINUTE) - 1)
            self.next_time.pop(sentence, None)
            return b""
        return None

    # --- output

    def on_tick(self) -> None:
        now = time.monotonic()
        for sentence, index in self.rate.items():
            per_minute = hmr3000.RATES_PER_MINUTE[index]
            if per_minute == 0:
                self.next_time.pop(sentence, None)
                continue
            period = 60.0 / per_minute
            due = self.next_time.setdefault(sentence, now + period)
            if now < due:
                continue
            # (late on a loaded machine: the next one a period after this, not a burst)
            self.next_time[sentence] = max(due + period, now)
            if not self.silent and self._hears_host():
                self.send(self.sentence(sentence))
                self.sent += 1
