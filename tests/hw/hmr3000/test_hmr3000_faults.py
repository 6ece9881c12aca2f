"""Faults on the compass line: silence, byte errors. No crash, errors counted, readings
back when the device is."""

import time

from mssr_drake.hw.hmr3000 import Hmr3000Driver
from mssr_drake.hw.hmr3000.emulator import Hmr3000Emulator
from mssr_drake.hw.link import SerialLink


def test_compass_silent_then_back():
    with Hmr3000Emulator(heading_deg=lambda: 20.0, rate_hz=20.0) as device:
        link = SerialLink(device.path, baudrate=19200)
        driver = Hmr3000Driver(link)
        driver.poll()                          # opens the port
        time.sleep(0.2)
        assert driver.poll()
        device.silent = True
        time.sleep(0.3)
        driver.poll()
        time.sleep(0.2)
        assert driver.poll() == []
        device.silent = False
        deadline, back = time.monotonic() + 1.0, []
        while not back and time.monotonic() < deadline:
            back = driver.poll()
            time.sleep(0.01)
        assert back and back[-1].heading_deg == 20.0                  # within 1 s
        link.close()


def test_compass_with_byte_errors_counts_bad_sentences():
    with Hmr3000Emulator(heading_deg=lambda: 33.3, rate_hz=50.0) as device:
        device.byte_error_rate = 0.02
        link = SerialLink(device.path, baudrate=19200)
        driver = Hmr3000Driver(link)
        readings = []
        deadline = time.monotonic() + 1.0
        while time.monotonic() < deadline:
            readings += driver.poll()
            time.sleep(0.01)
        link.close()
    assert readings and all(r.heading_deg == 33.3 for r in readings)
    assert driver.stream.errors > 0
