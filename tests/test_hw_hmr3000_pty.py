"""The HMR3000 compass LeafSystem against its emulator over a pseudo-terminal."""

import math
import time

import pytest
from pydrake.systems.analysis import Simulator

from mssr_drake.hw.emulators.hmr3000 import Hmr3000Emulator
from mssr_drake.hw.hmr3000 import Hmr3000Compass, Hmr3000Driver
from mssr_drake.hw.link import SerialLink


def _run(system, seconds):
    simulator = Simulator(system)
    simulator.set_target_realtime_rate(1.0)
    simulator.AdvanceTo(seconds)
    return simulator


def test_the_compass_system_latches_theta_and_its_age():
    with Hmr3000Emulator(heading_deg=lambda: 30.0, rate_hz=20.0) as device:
        link = SerialLink(device.path, baudrate=19200)
        compass = Hmr3000Compass(driver=Hmr3000Driver(link))
        simulator = _run(compass, 0.5)
        context = simulator.get_context()
        m = compass.GetOutputPort("heading").Eval(context)
        assert m.seq >= 3
        assert m.values[0, 0] == pytest.approx(math.radians(60.0), abs=1e-6)   # 90° − 30°
        assert compass.GetOutputPort("age").Eval(context)[0] < 0.2
        # Silent: the age grows (what a watchdog reads).
        device.silent = True
        simulator.AdvanceTo(1.0)
        assert compass.GetOutputPort("age").Eval(context)[0] > 0.3
        link.close()


def test_alarmed_readings_are_counted_not_used():
    with Hmr3000Emulator(heading_deg=lambda: 10.0, rate_hz=20.0) as device:
        device.alarm = True
        link = SerialLink(device.path, baudrate=19200)
        compass = Hmr3000Compass(driver=Hmr3000Driver(link))
        _run(compass, 0.4)
        assert compass.alarms >= 2
        link.close()


def test_a_port_that_fails_is_reopened():
    with Hmr3000Emulator(heading_deg=lambda: 45.0, rate_hz=20.0) as device:
        link = SerialLink(device.path, baudrate=19200, reconnect_period=0.1)
        driver = Hmr3000Driver(link)
        deadline = time.monotonic() + 0.3
        while time.monotonic() < deadline:
            driver.poll()
        before = driver.readings
        link.port.close()                  # as if unplugged: the next read fails
        deadline = time.monotonic() + 0.6
        while time.monotonic() < deadline:
            driver.poll()
            time.sleep(0.01)
        assert link.failures >= 1 and driver.readings > before
        link.close()
