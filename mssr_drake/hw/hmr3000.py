"""The Honeywell HMR3000 compass's NMEA 0183 output (docs/devices.md): the codec, no I/O.

Sentences such as ``$HCHDT,128.0,T*22`` (true heading) and
``$PTNTHPR,354.9,N,5.2,N,0.2,N*3A`` (heading, pitch, roll, each with its status:
N normal, O/P/C/L/M/… an alarm); the checksum is the XOR of the bytes between
``$`` and ``*``. :class:`CompassStream` turns the byte stream into readings.
"""

import dataclasses as dc
import math

import numpy as np

from mssr_drake.errors import MssrError
from mssr_drake.hw.device_system import MeasurementDevice
from mssr_drake.hw.lines import LineStream
from mssr_drake.hw.probe import DeviceProbe, ProbeSession
from mssr_drake.numeric import FLOAT, wrap_angle


class NmeaError(MssrError, ValueError):
    """A line that is not a valid NMEA sentence of the HMR3000."""


def checksum(body: bytes) -> int:
    value = 0
    for b in body:
        value ^= b
    return value


def encode_sentence(fields) -> bytes:
    body = ",".join(str(f) for f in fields).encode("ascii")
    if b"$" in body or b"*" in body:
        raise NmeaError("NMEA: a field may not hold '$' or '*'")
    return b"$" + body + b"*" + f"{checksum(body):02X}".encode() + b"\r\n"


def decode_sentence(line: bytes) -> list[str]:
    """The fields of one sentence (``line`` with or without its CR LF)."""
    line = bytes(line).strip(b"\r\n")
    if not line.startswith(b"$"):
        raise NmeaError(f"NMEA: {line[:20]!r} does not start with '$'")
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
    return text.split(",")


@dc.dataclass(frozen=True)
class CompassReading:
    heading_deg: float                   # 0–360, clockwise from north (true)
    pitch_deg: float = math.nan
    roll_deg: float = math.nan
    alarm: bool = False                  # a status other than N (e.g. magnetic disturbance)

    def plausible(self) -> bool:
        """A heading in [0, 360) and, where given, a pitch within ±90° and a roll ±180°."""
        return (0.0 <= self.heading_deg < 360.0
                and not abs(self.pitch_deg) > 90.0 and not abs(self.roll_deg) > 180.0)


def heading_text(heading_deg: float) -> str:
    """A heading as the HMR3000 prints it: to 0.1°, rounded first and then reduced to
    [0, 360), so 359.96° prints ``0.0``, never ``360.0`` (docs/devices.md)."""
    return f"{round(heading_deg % 360.0, 1) % 360.0:.1f}"


def heading_sentence(heading_deg: float) -> bytes:
    return encode_sentence(["HCHDT", heading_text(heading_deg), "T"])


def thpr_sentence(heading_deg: float, pitch_deg: float = 0.0, roll_deg: float = 0.0,
                  status: str = "N") -> bytes:
    return encode_sentence(["PTNTHPR", heading_text(heading_deg), status,
                            f"{pitch_deg:.1f}", status, f"{roll_deg:.1f}", status])


def decode_reading(fields: list[str]) -> CompassReading:
    """A reading from an HDT or PTNTHPR sentence's fields."""
    def number(text):
        value = float(text)
        if not math.isfinite(value):
            raise ValueError(text)
        return value

    try:
        if fields[0].endswith("HDT") and len(fields) == 3:
            return CompassReading(heading_deg=number(fields[1]))
        if fields[0] == "PTNTHPR" and len(fields) == 7:
            h, p, r = number(fields[1]), number(fields[3]), number(fields[5])
            return CompassReading(h, p, r, alarm=any(s != "N" for s in fields[2:7:2]))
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
    """Readings from the compass's byte stream; bad sentences counted, never raised."""

    def __init__(self):
        self.lines = LineStream(terminator=b"\n", max_length=82)
        self.errors = 0

    def feed(self, data: bytes) -> list[CompassReading]:
        out = []
        for line in self.lines.feed(data):
            try:
                out.append(decode_reading(decode_sentence(line)))
            except NmeaError:
                self.errors += 1
        return out


# --- the driver and the LeafSystem (host side)

class Hmr3000Driver:
    """Reads the compass's sentences from a :class:`~mssr_drake.hw.link.SerialLink`;
    ``poll()`` returns the readings that came since (the link reopens by itself)."""

    def __init__(self, link):
        self.link = link
        self.stream = CompassStream()
        self.readings = 0

    def poll(self) -> list[CompassReading]:
        out = self.stream.feed(self.link.read_available())
        self.readings += len(out)
        return out


class Hmr3000Compass(MeasurementDevice):
    """The HMR3000 on a serial port, as the navigation sees the simulated compass.

    .. pydrake_system::

        name: Hmr3000Compass
        output_ports:
        - heading
        - age

    Every ``period`` it polls the driver and latches the newest reading into state:
    ``heading`` is a ``Measurement`` of θ [rad] (the world's angle, counter-clockwise
    from x: ``theta_offset_deg`` − the compass heading; 90 when x is east), ``age`` how
    old it is [s] (inf before the first). Readings with an alarm status (not N: e.g. a
    magnetic disturbance) are counted in ``alarms`` and not used, and so are the readings
    no compass can give (a heading outside [0, 360), a pitch beyond ±90°, a roll beyond
    ±180°), in ``implausible``.
    """

    def __init__(self, *, driver: Hmr3000Driver, period: float = 0.02,
                 theta_offset_deg: float = 90.0):
        MeasurementDevice.__init__(self, name="heading", period=period)
        self.driver, self.offset = driver, theta_offset_deg
        self.alarms = self.implausible = 0

    def counters(self) -> dict:
        return {"alarms": self.alarms, "implausible": self.implausible,
                "bad_sentences": self.driver.stream.errors}

    def read(self, context):
        readings = self.driver.poll()
        plausible = [r for r in readings if r.plausible()]
        good = [r for r in plausible if not r.alarm]
        self.implausible += len(readings) - len(plausible)
        self.alarms += len(plausible) - len(good)
        if not good:
            return None
        theta = compass_heading_to_theta(good[-1].heading_deg, self.offset)
        return np.array([[theta]]), np.array([-1])


# --- mssr hw probe

def _probe(link, now) -> ProbeSession:
    driver = Hmr3000Driver(link)
    return ProbeSession(
        poll=lambda: [{"t": now(), "heading_deg": r.heading_deg, "pitch_deg": r.pitch_deg,
                       "roll_deg": r.roll_deg, "alarm": float(r.alarm)} for r in driver.poll()],
        summary=lambda: {"bad_sentences": driver.stream.errors})


PROBE = DeviceProbe("compass", baud=lambda hw: hw.compass_baud, open=_probe)
