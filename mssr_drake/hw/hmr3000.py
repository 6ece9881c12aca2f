"""The Honeywell HMR3000 compass's NMEA 0183 protocol (docs/devices.md): the codec, no I/O.

Sentences out, such as ``$HCHDT,128.0,T*22`` (true heading) and
``$PTNTHPR,354.9,N,5.2,N,0.2,N*3A`` (heading, pitch, roll, each with its status:
N normal, M/O low/high warning, L/P low/high alarm, C tuning) [HMR §3.10]; the
checksum is the XOR of the bytes between ``$`` and ``*``. Input: ``#`` configuration
commands (``#BAD=13*hh`` sets the HPR rate, ``#BAD?*78`` asks for it and is answered
``#13*hh``) and NMEA queries (``$PTNT,HPR*78``) [HMR §3.9, §4.4]; the ``#`` checksum
is the XOR of the bytes between ``#`` and ``*``. :class:`CompassStream` turns the
compass's byte stream into readings and command answers; :class:`Hmr3000Driver`
configures the compass and reads it.
"""

import dataclasses as dc
import math

import numpy as np

from mssr_drake.errors import MssrError
from mssr_drake.hw.device_system import MeasurementDevice
from mssr_drake.hw.lines import LineStream
from mssr_drake.hw.link import LinkWatch
from mssr_drake.hw.probe import DeviceProbe, ProbeSession
from mssr_drake.numeric import FLOAT, wrap_angle

#: The longest line: the NMEA 0183 limit, not stated in the guide (docs/devices.md §4).
MAX_LINE = 82

#: The sentence rates the compass can be set to, in sentences per minute [HMR §3.8]. The
#: rate commands take an index I into this table; the guide's own index table (§4.4, "see
#: table below") was not found, so I is taken as the position here (0 → 0 … 15 → 1200):
#: an assumption the driver does not rely on (it reads the rate back and watches the
#: sentences come).
RATES_PER_MINUTE = (0, 1, 2, 3, 6, 12, 20, 30, 60, 120, 180, 300, 413, 600, 825, 1200)

#: The parameter of each output's rate: ``#BAx=I`` sets it, ``#BAx?`` asks [HMR §4.4].
RATE_PARAMETERS = {"HDG": "BAA", "HDT": "BAB", "XDR": "BAC", "HPR": "BAD", "RCD": "BAE",
                   "CCD": "BAF", "ASCII": "BB0"}

#: The baud-rate parameter ``#BA4H=nT`` (active after a Force Reset or a power cycle), and
#: n for each rate [HMR §4.4].
BAUD_PARAMETER = "BA4H"
BAUD_INDEX = {1200: 2, 2400: 4, 4800: 8, 9600: 16, 19200: 32}

#: The queries the compass answers with one sentence of that kind [HMR §3.9].
QUERY_FIELDS = {"HDG": ("TNHCQ", "HDG"), "HDT": ("TNHCQ", "HDT"), "XDR": ("TNHCQ", "XDR"),
                "HPR": ("PTNT", "HPR"), "RCD": ("PTNT", "RCD"), "CCD": ("PTNT", "CCD")}

#: Status letters of the HPR sentence [HMR §3.10]: warnings keep their values, alarms null
#: the heading and the alarmed field, C while the analogue circuit is tuned.
NORMAL, WARNINGS, ALARMS, TUNING = "N", "MO", "LP", "C"


class NmeaError(MssrError, ValueError):
    """A line that is not a valid NMEA sentence or ``#`` command of the HMR3000."""


def checksum(body: bytes) -> int:
    value = 0
    for b in body:
        value ^= b
    return value


def _framed(start: bytes, body: bytes) -> bytes:
    if b"$" in body or b"*" in body or b"#" in body:
        raise NmeaError("NMEA: a field may not hold '$', '#' or '*'")
    return start + body + b"*" + f"{checksum(body):02X}".encode() + b"\r\n"


def encode_sentence(fields) -> bytes:
    return _framed(b"$", ",".join(str(f) for f in fields).encode("ascii"))


def encode_command(body: str) -> bytes:
    """A ``#`` input command or answer: ``#`` body ``*hh`` CR LF [HMR §4.4]."""
    return _framed(b"#", body.encode("ascii"))


def _unframe(line: bytes, start: bytes) -> str:
    line = bytes(line).strip(b"\r\n")
    if not line.startswith(start):
        raise NmeaError(f"NMEA: {line[:20]!r} does not start with {start.decode()!r}")
    star = line.rfind(b"*")
    if star < 0 or len(line) != star + 3:
        raise NmeaError(f"NMEA: {line[:20]!r} has no '*hh' checksum")
    body = line[1:star]
    try:
        given = int(line[star + 1:], 16)
        text = body.decode("ascii")
    except (ValueError, UnicodeDecodeError):
        raise NmeaError(f"NMEA: {line[:20]!r} is not ASCII with a hex checksum") from None
    if given != checksum(body):
        raise NmeaError(f"NMEA: checksum {given:02X}, computed {checksum(body):02X}")
    return text


def decode_sentence(line: bytes) -> list[str]:
    """The fields of one sentence (``line`` with or without its CR LF)."""
    return _unframe(line, b"$").split(",")


def decode_command(line: bytes) -> str:
    """The body of one ``#`` command or answer (``#BAD?*78`` → ``"BAD?"``)."""
    return _unframe(line, b"#")


def rate_index(per_minute: int) -> int:
    """The index I of a sentence rate [HMR §3.8]; a rate the compass does not have is an
    error."""
    if per_minute not in RATES_PER_MINUTE:
        raise NmeaError(f"HMR3000: {per_minute} sentences per minute is not a rate "
                        f"({', '.join(map(str, RATES_PER_MINUTE))})")
    return RATES_PER_MINUTE.index(per_minute)


def nearest_rate(per_minute: float) -> int:
    """The compass's rate nearest ``per_minute`` (sentences per minute)."""
    return min(RATES_PER_MINUTE, key=lambda r: abs(r - per_minute))


def set_rate_command(sentence: str, per_minute: int) -> bytes:
    """``#BAx=I*hh``: send ``sentence`` (HDG, HDT, XDR, HPR, RCD, CCD, ASCII) at
    ``per_minute`` [HMR §4.4]."""
    return encode_command(f"{_parameter(sentence)}={rate_index(per_minute)}")


def rate_query(sentence: str) -> bytes:
    """``#BAx?*hh``, answered ``#I*hh`` [HMR §4.4]."""
    return encode_command(f"{_parameter(sentence)}?")


def baud_command(baud: int) -> bytes:
    """``#BA4H=nT*hh`` (active after a reset or a power cycle) [HMR §4.4]."""
    if baud not in BAUD_INDEX:
        raise NmeaError(f"HMR3000: {baud} baud is not a rate ({', '.join(map(str, BAUD_INDEX))})")
    return encode_command(f"{BAUD_PARAMETER}={BAUD_INDEX[baud]}T")


def query(sentence: str) -> bytes:
    """The query for one sentence, e.g. ``$PTNT,HPR*78`` [HMR §3.9]."""
    if sentence not in QUERY_FIELDS:
        raise NmeaError(f"HMR3000: no query for {sentence!r} ({', '.join(QUERY_FIELDS)})")
    return encode_sentence(QUERY_FIELDS[sentence])


def _parameter(sentence: str) -> str:
    if sentence not in RATE_PARAMETERS:
        raise NmeaError(f"HMR3000: no sentence {sentence!r} ({', '.join(RATE_PARAMETERS)})")
    return RATE_PARAMETERS[sentence]


@dc.dataclass(frozen=True)
class CompassReading:
    heading_deg: float                   # 0–360, clockwise from north; NaN: null (an alarm)
    pitch_deg: float = math.nan
    roll_deg: float = math.nan
    alarm: bool = False                  # a status other than N: a warning, an alarm, tuning
    status: str = "NNN"                  # HPR's three letters (magnetic, pitch, roll)
    sentence: str = "HPR"                # the sentence it came in: HPR or HDT

    def plausible(self) -> bool:
        """A heading in [0, 360) and, where given, a pitch within ±90° and a roll ±180°."""
        return (0.0 <= self.heading_deg < 360.0
                and not abs(self.pitch_deg) > 90.0 and not abs(self.roll_deg) > 180.0)

    @property
    def warning(self) -> bool:
        """Only warnings (M, O) besides N: the values are kept [HMR §3.10]."""
        return self.alarm and not self.unusable

    @property
    def unusable(self) -> bool:
        """An alarm (L, P: the heading is null) or the circuit being tuned (C)."""
        return any(s in ALARMS + TUNING for s in self.status)


def heading_text(heading_deg: float) -> str:
    """A heading as the HMR3000 prints it: to 0.1°, rounded first and then reduced to
    [0, 360), so 359.96° prints ``0.0``, never ``360.0`` (docs/devices.md)."""
    return f"{round(heading_deg % 360.0, 1) % 360.0:.1f}"


def _value(x) -> str:
    """A field: one decimal, or null for None / NaN [HMR §3.10]."""
    return "" if x is None or x != x else f"{x:.1f}"


def heading_sentence(heading_deg) -> bytes:
    """``$HCHDT,h,T``: the true heading; null (None) when no variation is programmed or the
    heading cannot be computed [HMR §3.10]."""
    return encode_sentence(["HCHDT", "" if heading_deg is None or heading_deg != heading_deg
                            else heading_text(heading_deg), "T"])


def hdg_sentence(heading_deg, deviation_deg=None, variation_deg=None) -> bytes:
    """``$HCHDG,h,dev,E/W,var,E/W``: the magnetic heading, with deviation and variation
    (null fields where not programmed) [HMR §3.10]."""
    def signed(x):
        return ("", "") if x is None else (f"{abs(x):.1f}", "E" if x >= 0 else "W")

    h = "" if heading_deg is None or heading_deg != heading_deg else heading_text(heading_deg)
    return encode_sentence(["HCHDG", h, *signed(deviation_deg), *signed(variation_deg)])


def thpr_sentence(heading_deg, pitch_deg=0.0, roll_deg=0.0, status="N") -> bytes:
    """``$PTNTHPR,h,s,p,s,r,s``: ``status`` one letter for all three, or three letters
    (magnetic, pitch, roll); a None/NaN value is a null field. This is an encoder: it
    does not null the fields an alarm nulls (the emulator does, as the compass does)."""
    s = status * 3 if len(status) == 1 else status
    h = "" if heading_deg is None or heading_deg != heading_deg else heading_text(heading_deg)
    return encode_sentence(["PTNTHPR", h, s[0], _value(pitch_deg), s[1], _value(roll_deg), s[2]])


def xdr_sentence(pitch_deg, roll_deg, mag_mgauss) -> bytes:
    """``$HCXDR,A,p,D,PITCH,A,r,D,ROLL,G,x,,MAGX,G,y,,MAGY,G,z,,MAGZ,G,t,,MAGT`` with all
    six transducers [HMR §3.10]; ``mag_mgauss`` (x, y, z) in milligauss, MAGT their norm."""
    x, y, z = mag_mgauss
    t = math.sqrt(x * x + y * y + z * z)
    return encode_sentence(["HCXDR", "A", _value(pitch_deg), "D", "PITCH", "A",
                            _value(roll_deg), "D", "ROLL",
                            *[f for v, n in ((x, "MAGX"), (y, "MAGY"), (z, "MAGZ"), (t, "MAGT"))
                              for f in ("G", _value(v), "", n)]])


def ascii_heading(heading_deg) -> bytes:
    """The ASCII display output: four digits of heading in 0.1°, CR; ``----`` when out of
    range [HMR §3.8, §3.10]."""
    if heading_deg is None or heading_deg != heading_deg:
        return b"----\r"
    return f"{round((heading_deg % 360.0) * 10) % 3600:04d}\r".encode()


def decode_reading(fields: list[str]) -> CompassReading:
    """A reading from an HDT or PTNTHPR sentence's fields. A null field reads NaN (the HPR
    of an alarm); a null HDT heading is an :class:`NmeaError` (no reading) — the stream
    counts it apart."""
    def number(text, null_ok=False):
        if null_ok and text == "":
            return math.nan
        value = float(text)
        if not math.isfinite(value):
            raise ValueError(text)
        return value

    try:
        if fields[0].endswith("HDT") and len(fields) == 3:
            return CompassReading(heading_deg=number(fields[1]), sentence="HDT")
        if fields[0] == "PTNTHPR" and len(fields) == 7:
            status = "".join(fields[2:7:2])
            if len(status) != 3 or any(s not in NORMAL + WARNINGS + ALARMS + TUNING
                                       for s in status):
                raise ValueError(status)
            alarmed = any(s in ALARMS for s in status)
            h = number(fields[1], null_ok=alarmed)
            p, r = number(fields[3], null_ok=alarmed), number(fields[5], null_ok=alarmed)
            return CompassReading(h, p, r, alarm=status != "NNN", status=status)
    except ValueError:
        raise NmeaError(f"NMEA: {','.join(fields)[:40]!r}: not finite numbers") from None
    raise NmeaError(f"NMEA: {fields[0][:12]!r} with {len(fields)} fields is not a compass "
                    "sentence")


def compass_heading_to_theta(heading_deg: float, offset_deg: float = 90.0) -> float:
    """The robot's θ [rad] (counter-clockwise from the world's x) of a compass heading
    (clockwise from north): θ = offset − heading, wrapped; the default offset puts the
    world's x east."""
    return wrap_angle(math.radians(offset_deg - heading_deg), FLOAT)


class CompassStream:
    """Readings from the compass's byte stream; bad sentences counted, never raised.

    ``feed`` returns the readings (HDT and HPR); the answers to ``#`` queries (their
    bodies, ``"13"`` for ``#13*hh``) are appended to ``answers``. A null HDT heading (no
    variation programmed, or none computed) is counted in ``null_headings``, not in
    ``errors``; other sentences the compass sends (HDG, XDR, …) in ``other``."""

    def __init__(self):
        self.lines = LineStream(terminator=b"\n", max_length=MAX_LINE)
        self.errors = self.null_headings = self.other = 0
        self.answers: list[str] = []

    def feed(self, data: bytes) -> list[CompassReading]:
        out = []
        for line in self.lines.feed(data):
            try:
                if line.startswith(b"#"):
                    self.answers.append(decode_command(line))
                    continue
                fields = decode_sentence(line)
                if fields[0].endswith("HDT") and len(fields) == 3 and fields[1] == "":
                    self.null_headings += 1
                elif fields[0].endswith("HDT") or fields[0] == "PTNTHPR":
                    out.append(decode_reading(fields))
                else:
                    self.other += 1
            except NmeaError:
                self.errors += 1
        return out


# --- the driver and the LeafSystem (host side)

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


class Hmr3000Compass(MeasurementDevice):
    """The HMR3000 on a serial port, as the navigation sees the simulated compass.

    .. pydrake_system::

        name: Hmr3000Compass
        output_ports:
        - heading
        - age

    Every ``period`` it polls the driver (which sets the compass up: see
    :class:`Hmr3000Driver`) and latches the newest reading into state: ``heading`` is a
    ``Measurement`` of θ [rad] (the world's angle, counter-clockwise from x:
    ``theta_offset_deg`` − the compass heading; 90 when x is east), ``age`` how old it is
    [s] (inf before the first). Statuses [HMR §3.10]: a warning (M, O) keeps its values,
    which are used and counted in ``warnings``; an alarm (L, P: the heading is null) or
    tuning (C) is counted in ``alarms`` and not used; a null HDT heading (no variation
    programmed) is no reading (``null_headings``). Readings no compass can give (a heading
    outside [0, 360), a pitch beyond ±90°, a roll beyond ±180°) are counted in
    ``implausible`` and not used.
    """

    def __init__(self, *, driver: Hmr3000Driver, period: float = 0.02,
                 theta_offset_deg: float = 90.0):
        MeasurementDevice.__init__(self, name="heading", period=period)
        self.driver, self.offset = driver, theta_offset_deg
        self.alarms = self.implausible = self.warnings = 0

    def counters(self) -> dict:
        return {"alarms": self.alarms, "warnings": self.warnings,
                "implausible": self.implausible, **self.driver.counters()}

    def read(self, context):
        readings = self.driver.poll()
        usable = [r for r in readings if not r.unusable]
        plausible = [r for r in usable if r.plausible()]
        self.alarms += len(readings) - len(usable)
        self.implausible += len(usable) - len(plausible)
        self.warnings += sum(r.warning for r in plausible)
        if not plausible:
            return None
        theta = compass_heading_to_theta(plausible[-1].heading_deg, self.offset)
        return np.array([[theta]]), np.array([-1])


# --- mssr hw probe

def _probe(link, now) -> ProbeSession:
    driver = Hmr3000Driver(link)
    return ProbeSession(
        poll=lambda: [{"t": now(), "heading_deg": r.heading_deg, "pitch_deg": r.pitch_deg,
                       "roll_deg": r.roll_deg, "alarm": float(r.alarm)} for r in driver.poll()],
        summary=driver.counters)


PROBE = DeviceProbe("compass", baud=lambda hw: hw.compass_baud, open=_probe)
