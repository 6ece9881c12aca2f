"""The HMR3000 driver (docs/devices.md §4): the compass set up and read over a serial link
— its HPR rate asked, set only when it is not the one needed, and queries while it is
silent, every decision on the link's read times — and the ``PROBE`` that ``mssr hw probe``
reads it by.
"""

import math

from mssr_drake.hw.hmr3000.protocol import (
    CompassReading,
    CompassStream,
    NmeaError,
    query,
    rate_index,
    rate_query,
    set_rate_command,
    usable_readings,
)
from mssr_drake.hw.link import LinkWatch
from mssr_drake.hw.probe import DeviceProbe, ProbeSession


class Hmr3000Driver:
    """Reads the compass from a :class:`~mssr_drake.hw.link.SerialLink`, after setting it
    up; ``poll()`` returns the readings that came since (the link reopens by itself).

    A factory-fresh compass sends nothing (every rate 0) [HMR defaults table]; one a
    previous process left may be streaming anything. So at start-up, and again whenever
    the link has failed and come back, the driver asks the HPR rate (``#BAD?``, answered
    ``#I``) [HMR §4.4] and, only when it is not the one it needs, sets it (``#BAD=I``,
    counted in ``configurations``: the rates live in the compass's EEPROM [HMR §3.6]) and
    asks again. It is ``configured`` when the answer is its index (``rate_verified``) or,
    failing an answer, when HPR sentences come; another index after a set
    (``wrong_rates``), or nothing within :attr:`VERIFY_TIMEOUT`, sets it again, at most
    every :attr:`RECONFIGURE_PERIOD` and :attr:`MAX_SETS` times per start-up (then it
    only queries). While no reading has come for :attr:`QUERY_AFTER` it
    queries (``$PTNT,HPR*78``, answered by one HPR sentence [HMR §3.9]) every
    :attr:`QUERY_PERIOD`, so a compass that does not stream still gives headings; silent
    for :attr:`RECONFIGURE_AFTER` once configured, it is set up again (it may have been
    reset). Every decision is taken on the link's read times, so a replay writes where
    the run wrote.
    """

    #: [s] how long the rate's answer is waited for (the guide gives no time: a choice).
    VERIFY_TIMEOUT = 0.5
    RECONFIGURE_PERIOD = 1.0
    QUERY_AFTER = 0.3
    QUERY_PERIOD = 0.1
    RECONFIGURE_AFTER = 2.0
    #: EEPROM writes of the rate per start-up, at most.
    MAX_SETS = 3

    def __init__(self, link, *, hpr_per_minute: int = 600):
        self.link = link
        self.stream = CompassStream()
        self.hpr_per_minute = hpr_per_minute
        self.index = rate_index(hpr_per_minute)
        if self.index == 0:
            raise NmeaError("HMR3000: the driver needs an HPR rate above 0")
        self.readings = 0
        self.configured = False
        self.rate_verified = False
        self.configurations = self.queries = self.wrong_rates = 0
        self._link_watch = LinkWatch()     # the set-up is due on a new link
        self._set_at = self._last_reading_at = self._queried_at = -math.inf
        self._awaiting = False             # the rate's answer is due
        self._asking = True                # the next set-up only asks the rate
        self._sets = 0                     # rate writes since the start-up

    def _configure(self, now: float) -> None:
        self.configured = self.rate_verified = False
        self._set_at = now
        if self._asking:
            if self.link.write(rate_query("HPR")):
                self._awaiting = True
            return
        if self._sets >= self.MAX_SETS:
            return                         # (no more EEPROM writes: queries only)
        if self.link.write(set_rate_command("HPR", self.hpr_per_minute) + rate_query("HPR")):
            self.configurations += 1
            self._sets += 1
            self._awaiting = True

    def _check_answers(self, out, now: float) -> None:
        answers, self.stream.answers = self.stream.answers, []
        if not self._awaiting:
            return
        for answer in answers:
            if answer == str(self.index):
                self.configured = self.rate_verified = True
                self._awaiting = False
                return
            if answer.isdigit():           # another rate: set it (now, if it was asked)
                self.wrong_rates += not self._asking
                if self._asking:
                    self._set_at = -math.inf
                self._asking = self._awaiting = False
                return
        if any(r.sentence == "HPR" for r in out):  # (no queries are sent while awaiting)
            self.configured, self._awaiting = True, False
        elif now - self._set_at >= self.VERIFY_TIMEOUT:
            self._asking = self._awaiting = False

    def poll(self) -> list[CompassReading]:
        out = self.stream.feed(self.link.read_available())
        now = self.link.read_time
        now = 0.0 if now != now else now   # (a link without a clock)
        self.readings += len(out)
        if out:
            self._last_reading_at = now
        if self._link_watch.renewed(self.link):   # start-up, or the link has come back
            self.configured = self._awaiting = False
            self._asking, self._sets = True, 0
            self._set_at = -math.inf
        self._check_answers(out, now)
        if not self.configured and not self._awaiting \
                and now - self._set_at >= self.RECONFIGURE_PERIOD:
            self._configure(now)
        elif self.configured and now - self._last_reading_at >= self.RECONFIGURE_AFTER \
                and now - self._set_at >= self.RECONFIGURE_AFTER:
            self._asking = True            # (silent: it may have been reset; ask first)
            self._configure(now)
        if not self._awaiting and now - self._last_reading_at >= self.QUERY_AFTER \
                and now - self._queried_at >= self.QUERY_PERIOD:
            self._queried_at = now
            if self.link.write(query("HPR")):
                self.queries += 1
        return out

    def counters(self) -> dict:
        return {"configurations": self.configurations, "rate_verified": self.rate_verified,
                "wrong_rates": self.wrong_rates, "queries": self.queries,
                "null_headings": self.stream.null_headings,
                "bad_sentences": self.stream.errors}


# --- mssr hw probe

def _probe(link, now) -> ProbeSession:
    """The readings the hardware station would use (the same checks as
    :class:`~mssr_drake.hw.hmr3000.system.Hmr3000Compass`): an alarm's or a tuning's
    reading, and one no compass can give, are counted, not reported as readings."""
    driver = Hmr3000Driver(link)
    dropped = {"alarms": 0, "implausible": 0}

    def poll():
        readings, alarms, implausible = usable_readings(driver.poll())
        dropped["alarms"] += alarms
        dropped["implausible"] += implausible
        return [{"t": now(), "heading_deg": r.heading_deg, "pitch_deg": r.pitch_deg,
                 "roll_deg": r.roll_deg, "warning": float(r.warning)} for r in readings]

    return ProbeSession(poll=poll, summary=lambda: {**driver.counters(), **dropped})


PROBE = DeviceProbe("compass", baud=lambda hw: hw.compass_baud, open=_probe)
