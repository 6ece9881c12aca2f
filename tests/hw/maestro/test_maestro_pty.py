"""The tilt servo's LeafSystem and driver against the Maestro emulator over a pseudo-terminal."""

import math
import time

import pytest
import serial
from hypothesis import given
from hypothesis import strategies as st
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from mssr_drake.hw import maestro
from mssr_drake.hw.link import SerialLink
from mssr_drake.hw.maestro import MaestroDriver, MaestroTilt, ServoCalibration
from mssr_drake.hw.maestro.emulator import MaestroEmulator
from polling import DEADLINE, advance_until, poll_until


def test_the_mount_reaches_the_commanded_pitch():
    with MaestroEmulator() as device:
        link = SerialLink(device.path, baudrate=115200)
        builder = DiagramBuilder()
        tilt = builder.AddSystem(MaestroTilt(driver=MaestroDriver(link, channel=2)))
        command = builder.AddSystem(ConstantVectorSource([math.radians(20.0)]))
        builder.Connect(command.get_output_port(), tilt.GetInputPort("pitch_command"))
        simulator = Simulator(builder.Build())
        simulator.set_target_realtime_rate(1.0)
        context = tilt.GetMyContextFromRoot(simulator.get_context())
        pitch = tilt.GetOutputPort("pitch")
        advance_until(simulator, lambda root: abs(pitch.Eval(context)[0] - math.radians(20.0))
                      <= math.radians(0.1))  # 200 µs to go at 2000 µs/s: 0.1 s
        assert tilt.GetOutputPort("pitch").Eval(context)[0] == pytest.approx(
            math.radians(20.0), abs=math.radians(0.1))
        assert tilt.GetOutputPort("age").Eval(context)[0] < 0.1
        assert device.target[2] == 4 * (1500 + 200)
        counters = tilt.counters()
        assert counters["errors_at_start"] == [] and counters["device_errors"] == {}
        assert counters["implausible"] == 0 and device.speed[2] == maestro.DRIVER_SPEED
        link.close()


# --- the driver against the device's states and forms (docs/devices.md §2)

def _drive(driver, pitch_rad: float, *, timeout: float = DEADLINE):
    """Commands ``pitch_rad`` every 10 ms until the read-back pitch is there; the pitches
    read, in order (the last one within 0.1° of the command, unless the time ran out)."""
    seen, deadline = [], time.monotonic() + timeout
    while time.monotonic() < deadline:
        driver.command_pitch(pitch_rad)
        time.sleep(0.01)
        p = driver.poll()
        if p is not None:
            seen.append(p)
            if abs(p - pitch_rad) < math.radians(0.1):
                break
    return seen


def test_the_start_up_clears_and_reports_what_a_previous_process_left():
    # a protocol error left in the register, speed 1 (40 s for 1 ms) and acceleration 1
    with MaestroEmulator(start_us=1500, errors=1 << 4, speed_us_per_s=25.0,
                         acceleration_us_per_s2=312.5) as device:
        link = SerialLink(device.path, baudrate=115200)
        driver = MaestroDriver(link)
        t0 = time.monotonic()
        seen = _drive(driver, math.radians(20.0))
        assert seen and seen[-1] == pytest.approx(math.radians(20.0), abs=math.radians(0.1))
        assert time.monotonic() - t0 < 7.0       # 200 µs at speed 1 would take 8 s
        assert driver.errors_at_start == ["serial_protocol"]
        assert device.errors == 0 and device.faults == 0
        assert device.speed[0] == 80 and device.acceleration[0] == 0
        assert driver.counters()["device_errors"] == {}
        link.close()


def test_errors_the_device_reports_are_counted_and_the_mount_recovers():
    with MaestroEmulator() as device:             # factory: "Off" on an error
        link = SerialLink(device.path, baudrate=115200)
        driver = MaestroDriver(link, channel=1)
        assert _drive(driver, math.radians(10.0))[-1] == pytest.approx(math.radians(10.0),
                                                                        abs=math.radians(0.1))
        assert driver.errors_at_start == []
        device.inject(b"\x80")                   # a byte no command starts with: homed, Off
        assert device.target == {}
        assert poll_until(lambda: (driver.command_pitch(math.radians(10.0)), time.sleep(0.01),
                                    driver.poll(), driver.device_errors)[-1])
        assert dict(driver.device_errors) == {"serial_protocol": 1}
        assert _drive(driver, math.radians(-5.0))[-1] == pytest.approx(math.radians(-5.0),
                                                                        abs=math.radians(0.1))
        assert device.target == {1: 4 * (1500 - 50)}
        assert driver.counters()["implausible"] == 0
        link.close()


def test_the_pololu_protocol_reaches_the_maestro_with_that_device_number():
    with MaestroEmulator(device_number=13, crc=True) as device:
        link = SerialLink(device.path, baudrate=115200)
        ours = MaestroDriver(link, device_number=13, crc=True)
        assert _drive(ours, math.radians(5.0))[-1] == pytest.approx(math.radians(5.0),
                                                                     abs=math.radians(0.1))
        assert ours.errors_at_start == [] and not ours.device_errors
        link.close()
    with MaestroEmulator(device_number=13) as device:
        link = SerialLink(device.path, baudrate=115200)
        other = MaestroDriver(link, device_number=12)     # another Maestro's number
        assert _drive(other, math.radians(5.0), timeout=0.3) == []
        assert other.unanswered > 0 and device.target == {} and device.faults == 0
        link.close()


def test_a_crc_the_maestro_does_not_expect_is_reported():
    with MaestroEmulator() as device:
        link = SerialLink(device.path, baudrate=115200)
        driver = MaestroDriver(link, crc=True)            # the Maestro's CRC is off
        assert poll_until(lambda: (driver.request(4 * 1500), time.sleep(0.01), driver.poll(),
                                    driver.device_errors or driver.errors_at_start)[-1])
        assert "serial_protocol" in (driver.errors_at_start or []) + list(driver.device_errors)
        link.close()


class _Link:
    def __init__(self):
        self.written, self.incoming, self.failures = [], b"", 0

    def write(self, data):
        self.written.append(bytes(data))
        return True

    def read_available(self, wait=0.0):
        data, self.incoming = self.incoming, b""
        return data


def test_the_settings_go_again_after_a_reopened_link_or_a_reported_error():
    link = _Link()
    driver = MaestroDriver(link, channel=2)
    settings = maestro.set_speed(2, 80) + maestro.set_acceleration(2, 0)
    driver.request(6000)
    assert link.written == [settings, maestro.set_target(2, 6000) + maestro.get_position(2)
                            + maestro.get_errors()]
    link.incoming = bytes([0x70, 0x17, 0x00, 0x00])
    assert driver.poll_positions() == [6000] and driver.errors_at_start == []
    driver.request(6000)
    assert link.written[-1][:1] == bytes([maestro.SET_TARGET])        # no settings: not due
    link.failures += 1                                                 # the port reopened
    link.incoming = bytes([0x70, 0x17, 0x00, 0x00])
    driver.request(6000)
    assert link.written[-2] == settings
    link.incoming = bytes([0x70, 0x17, 0x10, 0x00])                   # first read: the start
    driver.poll()
    assert driver.errors_at_start == ["serial_protocol"]
    driver.request(6000)
    assert link.written[-2] == settings                               # after an error: again
    link.incoming = bytes([0x00, 0x00, 0x08, 0x00])                   # Off, then a CRC error
    assert driver.poll() is None and driver.off == 1
    assert dict(driver.device_errors) == {"serial_crc": 1}
    assert driver.counters()["implausible"] == 0


def test_answers_no_maestro_gives_are_dropped_and_resynchronised():
    link = _Link()
    driver = MaestroDriver(link)
    driver.request(6000)
    link.incoming = bytes([0x70, 0x17, 0x00, 0x80])    # bit 15: not a Maestro's register
    assert driver.poll() == pytest.approx(0.0)
    driver.request(6000)
    link.incoming = bytes([0x10, 0x00, 0x70, 0x17])    # shifted: 16 is no position
    assert driver.poll() is None
    assert driver.counters()["implausible"] == 2 and driver.buffer == bytearray()
    driver.request(6000)
    link.incoming = bytes([0x70])                      # half an answer, then the next request
    driver.poll()
    driver.request(6000)
    assert driver.unanswered == 1 and driver.buffer == bytearray()


class _ClockedLink(_Link):
    """A scripted link with the link clock's times (set by the test)."""

    def __init__(self):
        super().__init__()
        self.read_time = self.write_time = 0.0

    def write(self, data):
        self.write_time = self.read_time
        return super().write(data)


def test_late_answers_keep_their_request_and_old_ones_are_given_up():
    """The answers to a request that come after the next one went are still its own: a
    late Get Errors answer is an error, not the next position; answers missing past the
    answer time-out are given up, with the part of one that came."""
    link = _ClockedLink()
    driver = MaestroDriver(link, channel=0)
    driver.request(6000)
    link.incoming = bytes([0x70, 0x17, 0x00, 0x00])                  # 6000, no errors
    assert driver.poll_positions() == [6000] and driver.errors_at_start == []
    link.read_time = 0.02
    driver.request(6000)                                              # answered late …
    link.read_time = 0.04
    driver.request(6100)
    link.incoming = bytes([0x70, 0x17, 0x10, 0x00, 0xD4, 0x17, 0x00, 0x00])  # … both now
    assert driver.poll_positions() == [6000, 6100]
    assert driver.device_errors == {"serial_protocol": 1} and driver.unanswered == 0
    link.read_time = 0.06
    driver.request(6100)
    link.incoming = bytes([0xD4])                                     # half an answer, then
    driver.poll_positions()
    link.read_time = 0.06 + driver.ANSWER_TIMEOUT + 0.01              # nothing for too long
    driver.request(6200)
    link.incoming = bytes([0x38, 0x18, 0x00, 0x00])                   # 6200's answers
    assert driver.poll_positions() == [6200] and driver.unanswered == 1


@given(st.floats(1200, 1800), st.floats(-30, 30).filter(lambda v: abs(v) > 0.5),
       st.floats(-3.0, 3.0))
def test_any_pitch_on_any_calibration_is_a_target_within_the_range(centre, per_degree, pitch):
    """Clamped pitches never raise (a rounding error past the limit once did), and a
    servo mounted the other way (negative µs per degree) is clamped to its own range."""
    link = _Link()
    driver = MaestroDriver(link, calibration=ServoCalibration(centre_us=centre,
                                                              us_per_degree=per_degree))
    driver.command_pitch(pitch)
    batch = link.written[-1]
    assert batch[0] == maestro.SET_TARGET
    target = maestro.unpack14(batch[2], batch[3])
    assert 4 * 1000.0 - 1 <= target <= 4 * 2000.0 + 1


# --- docs/devices.md §2, "Worked bytes", row by row: our codec's bytes (moved from
# test_maestro_client.py, whose client checks the same rows with its own bytes against the
# emulator)


def test_codec_worked_set_target_1500_us_compact_and_pololu():
    assert maestro.set_target(0, 6000) == bytes.fromhex("84 00 70 2E")
    assert maestro.set_target(0, 6000, device_number=12) == bytes.fromhex("AA 0C 04 00 70 2E")


def test_codec_worked_set_target_1000_and_2000_us():
    assert maestro.set_target(0, 4000) == bytes.fromhex("84 00 20 1F")
    assert maestro.set_target(0, 8000) == bytes.fromhex("84 00 40 3E")


def test_codec_worked_get_position():
    assert maestro.get_position(0) == bytes.fromhex("90 00")
    assert maestro.decode_position(bytes.fromhex("70 17")) == 6000


def test_codec_worked_set_speed():
    assert maestro.set_speed(5, 140) == bytes.fromhex("87 05 0C 01")


def test_codec_worked_set_multiple_targets():
    assert maestro.set_multiple_targets(3, [0, 6000]) == bytes.fromhex("9F 02 03 00 00 70 2E")


def test_codec_worked_get_errors():
    assert maestro.get_errors() == bytes.fromhex("A1")
    assert maestro.decode_errors(bytes.fromhex("00 00")) == 0
    assert maestro.decode_errors(bytes.fromhex("10 00")) == maestro.SERIAL_PROTOCOL
    assert maestro.error_names(0x0018) == ["serial_crc", "serial_protocol"]
    with pytest.raises(maestro.MaestroError):
        maestro.decode_errors(bytes.fromhex("00 80"))              # no Maestro sets bit 15


def test_codec_worked_crc7():
    assert maestro.set_target(0, 6000, crc=True) == bytes.fromhex("84 00 70 2E 2B")
    assert maestro.crc7(bytes.fromhex("84 00 70 2E")) == 0x2B
    # Pololu's forum: the CRC covers the whole Pololu packet; AA 01 10 00 -> 6B
    assert maestro.crc7(bytes.fromhex("AA 01 10 00")) == 0x6B
    assert maestro.get_position(0, device_number=1, crc=True) == bytes.fromhex("AA 01 10 00 6B")
    with MaestroEmulator(crc=True) as d, serial.Serial(d.path, timeout=2.0) as port:
        port.write(maestro.set_target(0, 6000, crc=True) + maestro.get_position(0, crc=True))
        assert port.read(2) == bytes.fromhex("70 17")


@pytest.mark.parametrize("ticks", [1, 2, 45, 450])
def test_an_accelerating_servo_takes_its_time_however_coarsely_it_is_ticked(ticks):
    """A channel with an acceleration limit moves 4000 -> 6000 (¼ µs) at most as fast as the
    limit allows (2·√(d/a) = 0.566 s), whether the emulator advances it in 450 ticks of 1 ms
    or in one of 0.45 s (its thread held up on a loaded machine: it arrived early, and the
    client's ramp test failed)."""
    device = MaestroEmulator()
    try:
        ch, a = 2, 20
        device.acceleration[ch], device.positions[ch], device.targets[ch] = a, 4000.0, 6000
        device.velocity[ch] = 0.0
        device._last = 0.0
        for k in range(1, ticks + 1):
            device._advance(0.45 * k / ticks)
        assert device.positions[ch] < 6000               # not there at 0.45 s
        device._advance(2 * math.sqrt(2000 / (1250.0 * a)) + 0.01)
        assert device.positions[ch] == 6000               # there just after 0.566 s
    finally:
        device.close()
