"""The Honeywell HMR3000 compass's NMEA 0183 protocol (docs/devices.md §4): bytes ⇄ values,
no I/O.

Sentences out, such as ``$HCHDT,128.0,T*22`` (true heading) and
``$PTNTHPR,354.9,N,5.2,N,0.2,N*3A`` (heading, pitch, roll, each with its status:
N normal, M/O low/high warning, L/P low/high alarm, C tuning) [HMR §3.10]; the
checksum is the XOR of the bytes between ``$`` and ``*``. Input: ``#`` configuration
commands (``#BAD=13*hh`` sets the HPR rate, ``#BAD?*78`` asks for it and is answered
``#13*hh``) and NMEA queries (``$PTNT,HPR*78``) [HMR §3.9, §4.4]; the ``#`` checksum
is the XOR of the bytes between ``#`` and ``*``. :class:`CompassStream` turns the
compass's byte stream into readings and command answers; the driver
(:class:`~mssr_drake.hw.hmr3000.driver.Hmr3000Driver`) configures the compass and reads it.
"""

import dataclasses as dc
import math

from mssr_drake.errors import MssrError
from mssr_drake.hw.lines import LineStream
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


def usable_readings(readings) -> tuple[list, int, int]:
    """The readings a heading may be taken from (neither an alarm's nor a tuning's, and
    plausible), and how many were an alarm's or a tuning's and how many implausible — the
    hardware station's checks, and ``mssr hw probe``'s."""
    usable = [r for r in readings if not r.unusable]
    plausible = [r for r in usable if r.plausible()]
    return plausible, len(readings) - len(usable), len(usable) - len(plausible)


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
