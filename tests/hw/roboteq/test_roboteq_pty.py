"""The Roboteq base LeafSystem against its emulator over a pseudo-terminal."""

import math
import time

import numpy as np
import pytest
import serial
from hypothesis import given
from hypothesis import strategies as st
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from mssr_drake.hw.link import SerialLink
from mssr_drake.hw.roboteq import RoboteqBase, RoboteqDriver
from mssr_drake.hw.roboteq.emulator import RoboteqEmulator
from polling import DEADLINE, poll_until


def test_commands_drive_the_wheels_and_the_counts_give_their_speed():
    with RoboteqEmulator() as device:
        link = SerialLink(device.path, baudrate=115200)
        builder = DiagramBuilder()
        base = builder.AddSystem(RoboteqBase(driver=RoboteqDriver(link), watchdog_ms=200))
        command = builder.AddSystem(ConstantVectorSource([5.0, -3.0]))
        builder.Connect(command.get_output_port(), base.GetInputPort("wheel_speed_command"))
        diagram = builder.Build()
        simulator = Simulator(diagram)
        simulator.set_target_realtime_rate(1.0)
        context = base.GetMyContextFromRoot(simulator.get_context())
        samples = []
        for k in range(20, 41):          # 0.4 s … 0.8 s: one speed per control period
            simulator.AdvanceTo(0.02 * k)
            samples.append(base.GetOutputPort("wheel_speed_measured").Eval(context).copy())
        # Each speed is over the 20 ms between two queries: the emulator's thread, in this
        # process, answers some late on a loaded machine, so the median is what is checked.
        measured = np.median(samples, axis=0)
        rpm_r, rpm_l = round(5 * 60 / (2 * math.pi)), round(-3 * 60 / (2 * math.pi))
        np.testing.assert_allclose(device.rpm, [rpm_r, rpm_l])
        # RPM are whole numbers: 5 rad/s is 48 RPM = 5.03 rad/s
        np.testing.assert_allclose(measured, [rpm_r * 2 * math.pi / 60, rpm_l * 2 * math.pi / 60],
                                   rtol=0.15)
        assert base.GetOutputPort("age").Eval(context)[0] < 0.1
        assert device.watchdog_ms == 200
        # Commands stop coming (the control process gone): the base stops by itself.
        stopped_at = time.monotonic()
        link.close()
        poll_until(lambda: device.stopped_by_watchdog, clock=link.clock)
        assert device.stopped_by_watchdog and device.rpm == [0.0, 0.0]
        assert device.stop_time - stopped_at < 0.2 + 0.1


def test_stop_sends_zero_at_once():
    with RoboteqEmulator() as device:
        link = SerialLink(device.path, baudrate=115200)
        driver = RoboteqDriver(link)
        driver.command(10.0, 10.0)
        assert poll_until(lambda: device.rpm[0] > 0, clock=link.clock)
        RoboteqBase(driver=driver).stop()
        poll_until(lambda: device.rpm == [0.0, 0.0], clock=link.clock)
        assert device.rpm == [0.0, 0.0] and not device.stopped_by_watchdog
        link.close()


# --- start-up from the controller's power-on state and from what a previous process left

def _wait(condition, timeout=DEADLINE, step=None):
    """Polls ``condition`` (calling ``step`` first each time) until it holds or ``timeout``."""
    return poll_until(lambda: (step is not None and step(), condition())[-1], timeout=timeout)


def _driving(driver, right=0.0, left=0.0):
    """One control period's work: a command, then what came back."""
    def step():
        driver.command(right, left)
        driver.poll(time.monotonic())
    return step


def test_start_up_from_power_on_turns_the_echo_off_and_arms_the_watchdog():
    with RoboteqEmulator() as device:
        assert device.echo and device.watchdog_ms == 1000          # power-on [RQ]
        link = SerialLink(device.path, baudrate=115200)
        driver = RoboteqDriver(link)
        driver.configure(200)
        assert _wait(lambda: driver.watchdog_confirmed and driver.firmware is not None,
                     step=_driving(driver))
        assert not device.echo and device.watchdog_ms == 200
        assert driver.echo_off is True and driver.modes == [1, 1]
        assert driver.firmware.startswith("Roboteq v")
        assert driver.refused == 0 and driver.replies.errors == 0
        assert driver.replies.echoes > 0              # the start-up's own line was echoed
        link.close()


def test_start_up_stops_what_a_previous_process_left_running():
    """Echo off, watchdog off, both motors running: the start-up stops them before the
    first command, and arms the watchdog again."""
    with RoboteqEmulator() as device:
        before = serial.Serial(device.path, 115200, timeout=0.05)
        before.write(b"^ECHOF 1\r^RWD 0\r!S 1 300_!S 2 -300\r")
        assert _wait(lambda: device.rpm == [300.0, -300.0])
        before.close()                                 # the previous process is gone
        link = SerialLink(device.path, baudrate=115200)
        driver = RoboteqDriver(link)
        driver.configure(200)
        assert _wait(lambda: device.rpm == [0.0, 0.0] and device.watchdog_ms == 200)
        assert _wait(lambda: driver.watchdog_confirmed, step=lambda: driver.poll(0.0))
        assert driver.echo_off is True
        link.close()
        # nothing commands the motors now: the armed watchdog fires within 200 ms
        assert _wait(lambda: device.stopped_by_watchdog)


def test_a_controller_reset_behind_the_drivers_back_is_set_up_again():
    """Power-cycled while the link stayed open: it echoes again and its watchdog is back
    at 1000 ms; the driver sees the echo and sends the start-up again."""
    with RoboteqEmulator() as device:
        link = SerialLink(device.path, baudrate=115200)
        driver = RoboteqDriver(link, resend_after=5)
        driver.configure(200)
        assert _wait(lambda: driver.watchdog_confirmed, step=_driving(driver, 1.0, 1.0))
        device.power_cycle()
        assert device.echo and device.watchdog_ms == 1000
        assert _wait(lambda: driver.startups == 2 and driver.watchdog_confirmed,
                     step=_driving(driver, 1.0, 1.0))
        assert not device.echo and device.watchdog_ms == 200
        link.close()


def test_the_start_up_is_sent_again_after_the_link_comes_back():
    with RoboteqEmulator() as device:
        link = SerialLink(device.path, baudrate=115200, reconnect_period=0.05)
        driver = RoboteqDriver(link)
        driver.configure(200)
        assert _wait(lambda: driver.watchdog_confirmed, step=_driving(driver))
        link.port.close()                      # unplugged: the next write fails
        device.power_cycle()                   # and the controller lost its power meanwhile
        assert _wait(lambda: link.failures > 0, step=_driving(driver))
        # (a start-up written while the port is still closed is lost, and sent again)
        assert _wait(lambda: driver.startups >= 2 and driver.watchdog_confirmed,
                     step=_driving(driver))
        assert device.watchdog_ms == 200 and not device.echo
        link.close()


def test_a_controller_in_open_loop_mode_is_refused_with_a_clear_error():
    from mssr_drake.hw.roboteq import RoboteqError

    with RoboteqEmulator(operating_mode=0) as device:
        # a previous process left both motors running in open loop (!G: ‰ of full power)
        before = serial.Serial(device.path, 115200, timeout=0.05)
        before.write(b"^ECHOF 1\r^RWD 0\r!G 1 300_!G 2 -300\r")
        assert _wait(lambda: device.rpm == [300.0, -300.0])
        before.close()
        link = SerialLink(device.path, baudrate=115200)
        driver = RoboteqDriver(link)
        # refused while the diagram is built, before the simulation and any speed command
        with pytest.raises(RoboteqError, match=r"closed-loop speed.*\^MMOD 1 1") as refusal:
            RoboteqBase(driver=driver, watchdog_ms=200)
        assert "\n" not in str(refusal.value) and device.speed_commands == 0
        # the start-up's !G 0 stopped them (not the watchdog: it was off, then 200 ms)
        assert _wait(lambda: device.rpm == [0.0, 0.0])
        assert device.setpoint == [0.0, 0.0]
        link.close()


def test_counts_read_across_the_32_bit_wrap():
    """The counters wrap at ±2³¹ [RQ "C"]: the wheel speeds read on through it."""
    with RoboteqEmulator() as device:
        device.counts = [2**31 - 3000.0, -2**31 + 3000.0]     # 0.46 s before the wrap
        link = SerialLink(device.path, baudrate=115200)
        builder = DiagramBuilder()
        base = builder.AddSystem(RoboteqBase(driver=RoboteqDriver(link), watchdog_ms=200,
                                             max_wheel_speed=15.0))
        command = builder.AddSystem(ConstantVectorSource([5.0, -5.0]))
        builder.Connect(command.get_output_port(), base.GetInputPort("wheel_speed_command"))
        simulator = Simulator(builder.Build())
        simulator.set_target_realtime_rate(1.0)
        context = base.GetMyContextFromRoot(simulator.get_context())
        samples = []
        for k in range(10, 41):
            simulator.AdvanceTo(0.02 * k)
            samples.append(base.GetOutputPort("wheel_speed_measured").Eval(context).copy())
        link.close()
    assert device.counts[0] > 2**31 and device.counts[1] < -2**31      # it did wrap
    assert base.implausible == 0
    rpm = round(5 * 60 / (2 * math.pi))
    np.testing.assert_allclose(np.median(samples, axis=0),
                               [rpm * 2 * math.pi / 60, -rpm * 2 * math.pi / 60], rtol=0.15)
    assert np.max(np.abs(samples)) < 15.0


# --- the codec: lines with echo on and off

def test_answers_that_share_a_line_with_echo_are_kept():
    from mssr_drake.hw.roboteq import Echo, ReplyStream

    stream = ReplyStream()
    items = stream.items(b"!S 1 100_+\r!S 2 -100\r+\r?C\rC=12000:-11750\r"
                         b"!XYZ\r-\r?C_C=1:2\r!G 1 5000_-\r-!S 1 0\r+\r!S 2-\r\x06")
    assert items == [Echo("!S 1 100"), True, Echo("!S 2 -100"), True, Echo("?C"),
                     ("C", [12000, -11750]), Echo("!XYZ"), False, Echo("?C"), ("C", [1, 2]),
                     Echo("!G 1 5000"), False, False, Echo("!S 1 0"), True, Echo("!S 2"),
                     False]
    assert stream.errors == 0 and stream.present == 1
    assert stream.feed(b"FID=Roboteq v2.0 SDC2XXX 07/08/2019\r$1E=Roboteq v2.0\r") == [
        ("FID", "Roboteq v2.0 SDC2XXX 07/08/2019"), ("$1E", "Roboteq v2.0")]


@given(st.lists(st.tuples(st.integers(-2**31, 2**31 - 1), st.integers(-2**31, 2**31 - 1),
                          st.booleans(), st.booleans(), st.integers(1, 7)), max_size=12))
def test_replies_read_the_same_with_echo_on_or_off_in_any_chunks(exchanges):
    """Each exchange: a command line and a ?C, answered; echo on or off, a refusal or not,
    the bytes cut into chunks anywhere: the replies come out the same, in order."""
    from mssr_drake.hw.roboteq import ReplyStream, encode_reply, speed_command

    data, expected = b"", []
    for right, left, echo, refused, _ in exchanges:
        line = speed_command(right % 30000, -(left % 30000))
        parts = line[:-1].split(b"_")
        for part in parts:
            data += (part + b"_" if part is not parts[-1] else part + b"\r") if echo else b""
            data += b"-\r" if refused else b"+\r"
            expected.append(not refused)
        data += (b"?C\r" if echo else b"") + encode_reply("C", [right, left])
        expected.append(("C", [right, left]))
    stream, out = ReplyStream(), []
    cuts = [e[4] for e in exchanges] or [1]
    i, k = 0, 0
    while i < len(data):
        out += stream.feed(data[i:i + cuts[k % len(cuts)]])
        i += cuts[k % len(cuts)]
        k += 1
    assert out == expected and stream.errors == 0


@given(st.integers(-2**31, 2**31 - 1), st.integers(-10**6, 10**6))
def test_a_counter_delta_is_the_shorter_way_round(start, step):
    from mssr_drake.hw.roboteq import counter_delta
    from mssr_drake.hw.roboteq.emulator import wrap_int32

    assert counter_delta(wrap_int32(start + step), start) == step
    assert counter_delta(wrap_int32(start + step), start + 5 * 2**32) == step


def test_the_probe_reads_the_firmware_id_and_leaves_the_controller_as_it_was():
    from mssr_drake.hw.roboteq import PROBE

    with RoboteqEmulator() as device:
        link = SerialLink(device.path, baudrate=115200)
        session = PROBE.open(link, time.monotonic)
        readings = []
        assert _wait(lambda: readings and session.summary()["firmware"],
                     step=lambda: readings.extend(session.poll()))
        assert session.summary()["firmware"].startswith("Roboteq v")
        assert readings[-1]["counts_right"] == 0                # read with the echo on
        assert device.echo and device.watchdog_ms == 1000
        link.close()
