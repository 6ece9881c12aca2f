"""The Maestro driver (docs/devices.md §2): the tilt servo's channel over a serial link —
its settings at start-up, each request's Set Target, Get Position and Get Errors, the
answers matched to them on the link's clock — and the ``PROBE`` that ``mssr hw probe``
reads it by.
"""

import collections
import math
import time

from mssr_drake.hw.link import LinkWatch
from mssr_drake.hw.maestro.protocol import (
    MaestroError,
    ServoCalibration,
    _channel,
    decode_errors,
    decode_position,
    error_names,
    get_errors,
    get_position,
    set_acceleration,
    set_speed,
    set_target,
)
from mssr_drake.hw.probe import DeviceProbe, ProbeSession

#: The speed the driver sets [(0.25 µs)/(10 ms)]: 80 = 2000 µs/s, 100 µs (10°) in 50 ms —
#: slower than a hobby servo slews (≈ 60° in 0.15–0.2 s at 10 µs/°), so the Maestro's
#: position, which is the pulse it sends, stays where the servo is.
DRIVER_SPEED = 80


class MaestroDriver:
    """The tilt servo on a Maestro channel, over a SerialLink.

    ``device_number``: None speaks the compact protocol (a Maestro alone on its Command
    Port), a number the Pololu protocol (Maestros chained on one line, or a UART in
    detect-baud mode, whose first ``AA`` is the baud byte) [MAE §5.a, §5.c]. ``crc``: the
    Maestro's "Enable CRC" is set. ``speed``, ``acceleration``: what the driver sets on its
    channel at start-up, whatever the stored settings or a previous process left (None:
    leave the device's); they are set again after the link reopens (a replugged Maestro
    starts anew) and after an error the device reports (its bytes may have been lost).

    Each request is Set Target (if any), Get Position and Get Errors in one write; the
    first error register read after a (re)start is what the power-on or a previous process
    left (``errors_at_start``); later ones count in ``device_errors`` by name. Answers are
    taken in request order, late ones too (a late Get Errors answer read as the next
    request's position would hide an error); what has not come within
    :attr:`ANSWER_TIMEOUT` of its request, on the link's clock, is given up (its request
    counted in ``unanswered``) with any part of it that came.
    """

    #: [s] how long an answer is waited for: the Maestro answers at once [MAE §5.e]; this
    #: covers a loaded host and a USB frame or two (a choice).
    ANSWER_TIMEOUT = 0.2

    def __init__(self, link, *, channel: int = 0, calibration: ServoCalibration | None = None,
                 device_number: int | None = None, crc: bool = False,
                 speed: int | None = DRIVER_SPEED, acceleration: int | None = 0):
        self.link, self.channel = link, _channel(channel)
        self.calibration = calibration or ServoCalibration()
        if device_number is not None and not 0 <= device_number <= 0x7F:
            raise MaestroError(f"Maestro: device number {device_number} (0–127)")
        self.form = {"device_number": device_number, "crc": crc}
        self.settings = b""
        if speed is not None:
            self.settings += set_speed(channel, speed, **self.form)
        if acceleration is not None:
            self.settings += set_acceleration(channel, acceleration, **self.form)
        self.buffer = bytearray()
        # ("position" / "errors", the link time of its request), in request order
        self.expected = collections.deque()
        self.clamped = 0
        self.bad_positions = 0               # positions outside the calibrated range
        self.bad_registers = 0               # error registers with bits no Maestro sets
        self.off = 0                         # positions of 0: the channel sent no pulses
        self.unanswered = 0                  # requests whose answers had not all come
        self.errors_at_start = None          # names, once read
        self.device_errors = collections.Counter()
        self._link_watch = LinkWatch()       # the settings are due on a new link
        self._settings_due = True
        self._fresh = True
        self._positions = []

    def command_pitch(self, pitch_rad: float) -> None:
        """Sets the target (clamped to the servo's range; counted) and asks the position."""
        cal = self.calibration
        # (sorted: a servo mounted the other way has a negative µs per degree)
        lo, hi = sorted(math.radians((u - cal.centre_us) / cal.us_per_degree)
                        for u in (cal.min_us, cal.max_us))
        if not lo <= pitch_rad <= hi:
            self.clamped += 1
            pitch_rad = min(max(pitch_rad, lo), hi)
        # (the pulse held within the range too: a clamped pitch's round trip through
        # degrees may land a rounding error outside it)
        us = min(max(cal.centre_us + cal.us_per_degree * math.degrees(pitch_rad), cal.min_us),
                 cal.max_us)
        self.request(int(round(4 * us)))

    def request(self, target: int | None = None) -> None:
        """One request: the settings if due, then Set Target (``target`` ¼ µs, if given),
        Get Position and Get Errors."""
        self._receive()                     # late answers to earlier requests still count
        now, given_up = getattr(self.link, "read_time", math.nan), set()
        # (not a number: a link with no clock; every answer missing now is given up)
        while self.expected and not now - self.expected[0][1] < self.ANSWER_TIMEOUT:
            given_up.add(self.expected.popleft()[1])
        if given_up:
            self.unanswered += len(given_up)
            self.buffer.clear()             # (the part of an answer that came is theirs)
        if self._link_watch.renewed(self.link):   # the first request, or the port reopened
            self._settings_due, self._fresh = True, True
        if self._settings_due and self.settings:
            self._settings_due = not self.link.write(self.settings)
        batch = b"" if target is None else set_target(self.channel, target, **self.form)
        batch += get_position(self.channel, **self.form) + get_errors(**self.form)
        if self.link.write(batch):
            sent = getattr(self.link, "write_time", math.nan)
            self.expected.extend((kind, sent) for kind in ("position", "errors"))

    def poll_positions(self) -> list[int]:
        """The channel's positions [¼ µs; 0: no pulses] that came since the last call."""
        self._receive()
        positions, self._positions = self._positions, []
        return positions

    def poll(self) -> float | None:
        """The newest position's pitch [rad] among the answers that came, or None; a value
        outside the servo's calibrated range (a corrupted answer) is dropped and counted, a
        0 (the channel sends no pulses: before the first target, or an error homed it to
        "Off") counted in ``off``."""
        pulses = [p for p in self.poll_positions() if p]
        return self.calibration.pitch(pulses[-1]) if pulses else None

    def _receive(self) -> None:
        self.buffer += self.link.read_available()
        while len(self.buffer) >= 2:        # both answers are two bytes
            reply = bytes(self.buffer[:2])
            del self.buffer[:2]
            # An answer no request of ours is waiting for (a late one) is read as a position.
            kind = self.expected.popleft()[0] if self.expected else "position"
            if kind == "position":
                self._position(decode_position(reply))
            else:
                self._errors(reply)

    def _position(self, p: int) -> None:
        cal = self.calibration
        if p == 0:
            self.off += 1
            self._positions.append(0)
        elif 4 * cal.min_us <= p <= 4 * cal.max_us:
            self._positions.append(p)
        else:
            self.bad_positions += 1
            self._resync()

    def _errors(self, reply: bytes) -> None:
        try:
            bits = decode_errors(reply)
        except MaestroError:
            self.bad_registers += 1
            self._resync()
            return
        if self._fresh:
            self.errors_at_start, self._fresh = error_names(bits), False
        else:
            self.device_errors.update(error_names(bits))
        if bits:
            self._settings_due = True       # an error may have eaten the settings' bytes

    def _resync(self) -> None:
        """After an answer no Maestro gives, what follows it is dropped up to the next request."""
        self.buffer.clear()
        self.expected.clear()

    def counters(self) -> dict:
        return {"implausible": self.bad_positions + self.bad_registers,
                "clamped": self.clamped, "off": self.off, "unanswered": self.unanswered,
                "device_errors": dict(self.device_errors),
                "errors_at_start": self.errors_at_start}


# --- mssr hw probe

def _probe(link, now) -> ProbeSession:
    driver = MaestroDriver(link, speed=None, acceleration=None)   # (reads; sets nothing)

    def poll():
        driver.request()
        time.sleep(0.02)
        cal = driver.calibration
        return [{"t": now(), "position_us": p / 4.0,
                 "pitch_deg": math.degrees(cal.pitch(p)) if p else math.nan}
                for p in driver.poll_positions()]

    return ProbeSession(poll=poll, summary=lambda: {"errors_at_start": driver.errors_at_start,
                                                    "device_errors": dict(driver.device_errors)})


PROBE = DeviceProbe("tilt", baud=lambda hw: hw.tilt_baud, open=_probe)
