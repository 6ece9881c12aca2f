"""The Pololu Maestro servo controller's compact protocol (docs/devices.md): the codec, no I/O.

Set Target ``0x84, channel, target & 0x7F, target >> 7`` (target in quarter-µs),
Get Position ``0x90, channel`` answered by two bytes, low first. The tilt mount's
pitch maps linearly onto the servo's pulse (:class:`ServoCalibration`).
"""

import dataclasses as dc
import math
import time

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from mssr_drake.errors import MssrError
from mssr_drake.hw.device_system import declare_sample_age
from mssr_drake.hw.probe import DeviceProbe, ProbeSession

SET_TARGET, GET_POSITION = 0x84, 0x90


class MaestroError(MssrError, ValueError):
    """A command or reply that the compact protocol cannot carry."""


def set_target(channel: int, target_quarter_us: int) -> bytes:
    if not 0 <= channel <= 23:
        raise MaestroError(f"Maestro: channel {channel} (0–23)")
    if not 0 <= target_quarter_us <= 0x3FFF:
        raise MaestroError(f"Maestro: target {target_quarter_us} (0–16383 quarter-µs)")
    return bytes([SET_TARGET, channel, target_quarter_us & 0x7F, target_quarter_us >> 7])


def get_position(channel: int) -> bytes:
    if not 0 <= channel <= 23:
        raise MaestroError(f"Maestro: channel {channel} (0–23)")
    return bytes([GET_POSITION, channel])


def decode_position(reply: bytes) -> int:
    if len(reply) != 2:
        raise MaestroError(f"Maestro: a position is 2 bytes, not {len(reply)}")
    return reply[0] | (reply[1] << 8)


@dc.dataclass(frozen=True)
class ServoCalibration:
    """Pitch ⇄ pulse: ``centre_us`` at 0°, ``us_per_degree`` nose up, within the limits."""

    centre_us: float = 1500.0
    us_per_degree: float = 10.0
    min_us: float = 1000.0
    max_us: float = 2000.0

    def target(self, pitch_rad: float) -> int:
        us = self.centre_us + self.us_per_degree * math.degrees(pitch_rad)
        if not self.min_us <= us <= self.max_us:
            raise MaestroError(f"Maestro: pitch {math.degrees(pitch_rad):.1f}° needs {us:.0f} µs, "
                               f"outside [{self.min_us:g}, {self.max_us:g}]")
        return int(round(4 * us))

    def pitch(self, target_quarter_us: int) -> float:
        return math.radians((target_quarter_us / 4.0 - self.centre_us) / self.us_per_degree)


class CommandStream:
    """The emulator's side: Set Target and Get Position commands from the host's bytes.
    ``feed`` returns ("target", channel, value) and ("position?", channel) tuples; a byte
    that starts no command is skipped and counted."""

    def __init__(self):
        self.buffer = bytearray()
        self.skipped = 0

    def feed(self, data: bytes) -> list[tuple]:
        self.buffer += data
        out = []
        while self.buffer:
            b = self.buffer[0]
            if b == SET_TARGET:
                if len(self.buffer) < 4:
                    break
                ch, lo, hi = self.buffer[1], self.buffer[2], self.buffer[3]
                if ch > 23 or lo > 0x7F or hi > 0x7F:
                    self.skipped += 1
                    del self.buffer[0]
                    continue
                out.append(("target", ch, lo | (hi << 7)))
                del self.buffer[:4]
            elif b == GET_POSITION:
                if len(self.buffer) < 2:
                    break
                if self.buffer[1] > 23:
                    self.skipped += 1
                    del self.buffer[0]
                    continue
                out.append(("position?", self.buffer[1]))
                del self.buffer[:2]
            else:
                self.skipped += 1
                del self.buffer[0]
        return out


# --- the driver and the LeafSystem (host side)

class MaestroDriver:
    """The tilt servo on a Maestro channel, over a SerialLink."""

    def __init__(self, link, *, channel: int = 0, calibration: ServoCalibration | None = None):
        self.link, self.channel = link, channel
        self.calibration = calibration or ServoCalibration()
        self.buffer = bytearray()
        self.clamped = 0
        self.bad_positions = 0

    def command_pitch(self, pitch_rad: float) -> None:
        """Sets the target (clamped to the servo's range; counted) and asks the position."""
        cal = self.calibration
        lo, hi = (math.radians((u - cal.centre_us) / cal.us_per_degree)
                  for u in (cal.min_us, cal.max_us))
        if not lo <= pitch_rad <= hi:
            self.clamped += 1
            pitch_rad = min(max(pitch_rad, lo), hi)
        self.buffer.clear()        # an answer still pending is dropped: no misaligned pairs
        self.link.write(set_target(self.channel, cal.target(pitch_rad))
                        + get_position(self.channel))

    def poll(self) -> float | None:
        """The newest position's pitch [rad] among the answers that came, or None; a value
        outside the servo's calibrated range (a corrupted answer) is dropped and counted."""
        self.buffer += self.link.read_available()
        latest = None
        while len(self.buffer) >= 2:
            target = decode_position(bytes(self.buffer[:2]))
            del self.buffer[:2]
            if 4 * self.calibration.min_us <= target <= 4 * self.calibration.max_us:
                latest = self.calibration.pitch(target)
            else:
                self.bad_positions += 1
        return latest


class MaestroTilt(LeafSystem):
    """The laser's tilt mount on a Maestro: commanded by pitch, its position read back.

    .. pydrake_system::

        name: MaestroTilt
        input_ports:
        - pitch_command
        output_ports:
        - pitch
        - age

    A publish event every ``period`` sets the target and asks for the position; an update
    latches the position's pitch [rad]; ``age`` is how old it is [s]. A pitch outside
    the servo's calibrated range is clamped to it (and counted).
    """

    def __init__(self, *, driver: MaestroDriver, period: float = 0.02):
        LeafSystem.__init__(self)
        self.driver = driver
        self._command = self.DeclareVectorInputPort("pitch_command", 1)
        self._state = self.DeclareDiscreteState(np.array([np.nan, np.nan]))   # pitch, time
        self.DeclareVectorOutputPort(
            "pitch", BasicVector(1),
            lambda c, o: o.SetAtIndex(0, c.get_discrete_state(self._state).value()[0]),
            prerequisites_of_calc={self.discrete_state_ticket(self._state)})
        declare_sample_age(self, self._state, 1)
        self.DeclarePeriodicPublishEvent(period, 0.0, self._publish)
        self.DeclarePeriodicDiscreteUpdateEvent(period, period / 2, self._update)

    def counters(self) -> dict:
        return {"implausible": self.driver.bad_positions, "clamped": self.driver.clamped}

    def _publish(self, context):
        pitch = float(self._command.Eval(context)[0])
        if math.isfinite(pitch):
            self.driver.command_pitch(pitch)

    def _update(self, context, discrete_state):
        pitch = self.driver.poll()
        if pitch is not None:
            discrete_state.get_mutable_vector(self._state).SetFromVector(
                [pitch, context.get_time()])


# --- mssr hw probe

def _probe(link, now) -> ProbeSession:
    driver = MaestroDriver(link)

    def poll():
        link.write(get_position(driver.channel))
        time.sleep(0.02)
        pitch = driver.poll()
        return [] if pitch is None else [{"t": now(), "pitch_deg": math.degrees(pitch)}]

    return ProbeSession(poll=poll)


PROBE = DeviceProbe("tilt", baud=lambda hw: hw.tilt_baud, open=_probe)
