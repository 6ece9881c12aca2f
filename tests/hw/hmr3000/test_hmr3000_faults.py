"""Faults on the compass line: silence, byte errors. No crash, errors counted, readings
back when the device is."""

import time

from mssr_drake.hw.hmr3000 import Hmr3000Driver
from mssr_drake.hw.hmr3000.emulator import Hmr3000Emulator
from mssr_drake.hw.link import SerialLink
from polling import collect_until, poll_until


def test_compass_silent_then_back():
    with Hmr3000Emulator(heading_deg=lambda: 20.0, rate_hz=20.0) as device:
        link = SerialLink(device.path, baudrate=19200)
        driver = Hmr3000Driver(link)
        driver.poll()                          # opens the port
        assert poll_until(driver.poll, clock=link.clock)
        device.silent = True
        time.sleep(0.3)
        driver.poll()
        time.sleep(0.2)
        assert driver.poll() == []
        device.silent = False
        back = poll_until(driver.poll, clock=link.clock)
        assert back and back[-1].heading_deg == 20.0                  # (at 20 Hz)
        link.close()


def test_compass_with_byte_errors_counts_bad_sentences():
    with Hmr3000Emulator(heading_deg=lambda: 33.3, rate_hz=50.0) as device:
        device.byte_error_rate = 0.02
        link = SerialLink(device.path, baudrate=19200)
        driver = Hmr3000Driver(link)
        readings = collect_until(driver.poll, lambda r: len(r) >= 20 and driver.stream.errors > 0,
                                 clock=link.clock)
        link.close()
    assert readings and all(r.heading_deg == 33.3 for r in readings)
    assert driver.stream.errors > 0
