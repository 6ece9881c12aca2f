"""The HMR3000 compass LeafSystem against its emulator over a pseudo-terminal."""

import math

import pytest
from pydrake.systems.analysis import Simulator

from mssr_drake.hw import hmr3000
from mssr_drake.hw.hmr3000 import Hmr3000Compass, Hmr3000Driver
from mssr_drake.hw.hmr3000.emulator import Hmr3000Emulator
from mssr_drake.hw.link import SerialLink
from polling import advance_until, collect_until


def _run(system, seconds=0.0, until=None):
    """A real-time simulator of ``system`` advanced ``seconds``, then on until
    ``until(context)`` holds (polled: the compass's sentences come on its own clock)."""
    simulator = Simulator(system)
    simulator.set_target_realtime_rate(1.0)
    simulator.AdvanceTo(seconds)
    if until is not None:
        advance_until(simulator, until)
    return simulator


def test_the_compass_system_latches_theta_and_its_age():
    with Hmr3000Emulator(heading_deg=lambda: 30.0, rate_hz=20.0) as device:
        link = SerialLink(device.path, baudrate=19200)
        compass = Hmr3000Compass(driver=Hmr3000Driver(link))
        heading = compass.GetOutputPort("heading")
        simulator = _run(compass, until=lambda context: heading.Eval(context).seq >= 3)
        context = simulator.get_context()
        m = compass.GetOutputPort("heading").Eval(context)
        assert m.seq >= 3
        assert m.values[0, 0] == pytest.approx(math.radians(60.0), abs=1e-6)   # 90° − 30°
        assert compass.GetOutputPort("age").Eval(context)[0] < 0.2
        # Silent: the age grows (what a watchdog reads).
        device.silent = True
        simulator.AdvanceTo(context.get_time() + 0.5)
        assert compass.GetOutputPort("age").Eval(context)[0] > 0.3
        link.close()


def test_alarmed_readings_are_counted_not_used():
    with Hmr3000Emulator(heading_deg=lambda: 10.0, rate_hz=20.0) as device:
        device.magnetic_status = "P"          # a magnetic high alarm: the heading is null
        link = SerialLink(device.path, baudrate=19200)
        compass = Hmr3000Compass(driver=Hmr3000Driver(link))
        _run(compass, until=lambda context: compass.alarms >= 2)
        assert compass.alarms >= 2
        link.close()


def test_a_port_that_fails_is_reopened():
    with Hmr3000Emulator(heading_deg=lambda: 45.0, rate_hz=20.0) as device:
        link = SerialLink(device.path, baudrate=19200, reconnect_period=0.1)
        driver = Hmr3000Driver(link)
        collect_until(driver.poll, lambda r: len(r) >= 1, clock=link.clock)
        before = driver.readings
        link.port.close()                  # as if unplugged: the next read fails
        collect_until(driver.poll, lambda r: link.failures >= 1 and driver.readings > before,
                      clock=link.clock)
        assert link.failures >= 1 and driver.readings > before
        link.close()


def _poll_until(driver, condition, seconds=None):
    """Polls every 10 ms until ``condition(readings so far)`` (or ``seconds``, by default
    the shared deadline)."""
    if seconds is None:
        return collect_until(driver.poll, condition)
    return collect_until(driver.poll, condition, timeout=seconds)


def test_the_driver_sets_up_a_factory_fresh_compass():
    """Factory-fresh, the compass says nothing (every rate 0): the driver sets the HPR rate
    (#BAD=13: 600 a minute), reads it back (#13) and the sentences come."""
    with Hmr3000Emulator(heading_deg=lambda: 77.7) as device:
        assert all(i == 0 for i in device.rate.values())
        link = SerialLink(device.path, baudrate=19200)
        driver = Hmr3000Driver(link)
        readings = _poll_until(driver, lambda r: len(r) >= 5 and driver.rate_verified)
        assert driver.rate_verified and driver.configured and driver.configurations == 1
        assert device.rate["HPR"] == 13 and device.sent >= 4          # it streams now
        assert len(readings) >= 5 and all(r.heading_deg == 77.7 for r in readings)
        link.close()


def test_the_driver_takes_over_a_compass_left_streaming():
    """A previous process left HPR at 1200 a minute and HDG on: the driver sets its rate,
    verifies it, and reads HPR (the HDG sentences are counted, not readings)."""
    with Hmr3000Emulator(heading_deg=lambda: 12.3, rates={"HPR": 1200, "HDG": 600}) as device:
        link = SerialLink(device.path, baudrate=19200)
        driver = Hmr3000Driver(link)
        readings = _poll_until(driver, lambda r: driver.rate_verified and len(r) >= 10)
        assert driver.rate_verified and device.rate["HPR"] == 13
        assert readings and all(r.heading_deg == 12.3 for r in readings)
        assert driver.stream.other > 0 and driver.stream.errors == 0
        link.close()


def test_a_compass_already_at_the_rate_is_not_written():
    """The rates live in the compass's EEPROM: one already at 600 a minute is only asked."""
    with Hmr3000Emulator(heading_deg=lambda: 5.0, rates={"HPR": 600}) as device:
        link = SerialLink(device.path, baudrate=19200)
        driver = Hmr3000Driver(link)
        _poll_until(driver, lambda r: driver.rate_verified)
        assert driver.rate_verified and driver.configurations == 0
        link.close()


def test_a_compass_that_keeps_another_rate_is_written_a_few_times_only():
    """An index table that differs (the answer never the index set): a few writes, each
    after the reconfigure period, then queries only."""
    with Hmr3000Emulator(heading_deg=lambda: 5.0) as device:
        device.rate_offset = 1               # (this compass stores every index one off)
        link = SerialLink(device.path, baudrate=19200)
        driver = Hmr3000Driver(link)
        driver.RECONFIGURE_PERIOD = 0.2
        readings = _poll_until(driver, lambda r: driver.configurations >= 3 and len(r) >= 3)
        _poll_until(driver, lambda r: False, seconds=1.0)
        assert driver.configurations == driver.MAX_SETS and not driver.rate_verified
        assert driver.wrong_rates >= 2 and readings
        link.close()


def test_a_compass_that_will_not_stream_is_queried():
    """A compass that takes no '#' command (nothing answered, nothing streams): the driver
    queries $PTNT,HPR and reads the answers, and keeps trying to set it up."""
    with Hmr3000Emulator(heading_deg=lambda: 200.0) as device:
        device._command = lambda body: None              # deaf to configuration
        link = SerialLink(device.path, baudrate=19200)
        driver = Hmr3000Driver(link)
        readings = _poll_until(driver, lambda r: len(r) >= 5)
        assert len(readings) >= 5 and all(r.heading_deg == 200.0 for r in readings)
        assert driver.queries >= 5 and not driver.configured
        assert device.answered >= 5 and device.sent == 0
        _poll_until(driver, lambda r: driver.configurations >= 2)
        assert driver.configurations >= 2                # tried again, a second later
        link.close()


def test_the_driver_sets_the_compass_up_again_after_the_link_returns():
    """Configured; then the port fails (unplugged) while the compass is reset to its
    factory rates: when the link is back the driver sets it up again."""
    with Hmr3000Emulator(heading_deg=lambda: 45.0) as device:
        link = SerialLink(device.path, baudrate=19200, reconnect_period=0.1)
        driver = Hmr3000Driver(link)
        _poll_until(driver, lambda r: driver.rate_verified and r)
        assert driver.configurations == 1
        device.rate = {s: 0 for s in device.rate}        # factory settings
        link.port.close()                                # as if unplugged
        _poll_until(driver, lambda r: driver.configurations >= 2 and driver.rate_verified)
        readings = _poll_until(driver, lambda r: len(r) >= 3)
        assert link.failures >= 1 and driver.configurations == 2 and driver.rate_verified
        assert device.rate["HPR"] == 13 and len(readings) >= 3
        link.close()


def test_warnings_are_used_and_counted():
    with Hmr3000Emulator(heading_deg=lambda: 10.0, rate_hz=20.0) as device:
        device.magnetic_status = "O"                     # a high warning keeps the values
        link = SerialLink(device.path, baudrate=19200)
        compass = Hmr3000Compass(driver=Hmr3000Driver(link))
        heading = compass.GetOutputPort("heading")
        simulator = _run(compass, until=lambda context: heading.Eval(context).seq >= 2
                         and compass.counters()["warnings"] >= 2)
        m = compass.GetOutputPort("heading").Eval(simulator.get_context())
        assert m.seq >= 2 and m.values[0, 0] == pytest.approx(math.radians(80.0))
        counters = compass.counters()
        assert counters["warnings"] >= 2 and counters["alarms"] == 0
        link.close()


# --- docs/devices.md §4, "Worked lines", byte for byte: our codec (moved from
# test_hmr3000_client.py, whose client checks the same lines with its own checksum, and the
# emulator's)


@pytest.mark.parametrize("line, made", [
    (b"$HCHDT,128.0,T*22", lambda: hmr3000.heading_sentence(128.0)),
    (b"$HCHDT,86.2,T*15", lambda: hmr3000.heading_sentence(86.2)),
    (b"$HCHDT,,T*07", lambda: hmr3000.heading_sentence(None)),
    (b"$PTNTHPR,354.9,N,5.2,N,0.2,N*3A", lambda: hmr3000.thpr_sentence(354.9, 5.2, 0.2)),
    (b"$PTNTHPR,90.0,N,-1.5,N,0.3,N*27", lambda: hmr3000.thpr_sentence(90.0, -1.5, 0.3)),
    (b"$PTNTHPR,,P,12.0,N,-3.1,N*18", lambda: hmr3000.thpr_sentence(None, 12.0, -3.1, "PNN")),
    (b"$HCHDG,85.8,0.0,E,0.0,E*77", lambda: hmr3000.hdg_sentence(85.8, 0.0, 0.0)),
    (b"$PTNT,HPR*78", lambda: hmr3000.query("HPR")),
    (b"$TNHCQ,HDT*34", lambda: hmr3000.query("HDT")),
    (b"#BAD?*78", lambda: hmr3000.rate_query("HPR")),
])
def test_the_worked_lines_of_devices_md(line, made):
    assert made() == line + b"\r\n"
