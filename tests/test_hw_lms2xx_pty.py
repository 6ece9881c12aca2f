"""The LMS 2xx driver against its emulator over a real pseudo-terminal."""

import time

import numpy as np
import pytest

from mssr_drake.hw import lms2xx as lms
from mssr_drake.hw.emulators.lms2xx import Lms2xxEmulator
from mssr_drake.hw.link import SerialLink


def _words(n):
    return (np.arange(n, dtype=np.uint16) * 7 + 500) | (np.uint16(3) << 13)


def _poll(driver, seconds):
    scans = []
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        scans += driver.poll()
        time.sleep(0.01)
    return scans


@pytest.mark.parametrize("power_on_baud", [9600, 38400])
def test_start_up_finds_the_rate_sets_the_variant_raises_the_rate_and_streams(power_on_baud):
    with Lms2xxEmulator(scan_words=_words) as device:
        device.baud = power_on_baud
        link = SerialLink(device.path, baudrate=9600, timeout=0.02)
        driver = lms.Lms2xxDriver(link, variant=(100, 50), baud=38400)
        driver.start()
        assert device.baud == 38400 and device.variant == (100, 50) and device.streaming
        assert driver.type_string.startswith("LMS211")
        scans = _poll(driver, 0.6)
        driver.stop()
        link.close()
    assert len(scans) >= 3                              # ~10 scans/s at 38400 baud
    for s in scans:
        np.testing.assert_array_equal(s.words, _words(201))
        assert s.unit == lms.UNIT_MM and np.all(s.flags() == 3)


def test_garbage_on_the_line_costs_no_scan_after_it():
    with Lms2xxEmulator(scan_words=_words) as device:
        link = SerialLink(device.path, baudrate=9600, timeout=0.02)
        driver = lms.Lms2xxDriver(link, variant=(180, 100), baud=38400)
        driver.start()
        _poll(driver, 0.3)
        before = driver.scans
        rng = np.random.default_rng(1)
        device.garbage = bytes([0x02, 0x80, 0xFF, 0x03]) + rng.integers(0, 256, 300,
                                                                        dtype=np.uint8).tobytes()
        scans = _poll(driver, 0.5)
        link.close()
    assert driver.scans > before and scans
    assert all(np.array_equal(s.words, _words(181)) for s in scans)
    assert driver.stream.counters.bytes_skipped >= 300


def test_no_scanner_on_the_line_is_a_clear_error():
    with Lms2xxEmulator() as device:
        device.baud = 500000                  # at a rate the driver does not try first
        link = SerialLink(device.path, baudrate=9600, timeout=0.02)
        with pytest.raises(lms.LmsProtocolError, match="no answer"):
            lms.Lms2xxDriver(link, reply_timeout=0.1).start()
        link.close()


def test_the_scanner_system_makes_laser_scans_like_the_simulated_one():
    from pydrake.systems.analysis import Simulator

    from mssr_drake.lms import beam_angles
    from mssr_drake.scenario import LaserScannerParams

    params = LaserScannerParams(field_of_view_deg=180.0, mode="sweep", sweep_start_time=0.0)
    with Lms2xxEmulator(scan_words=_words) as device:
        link = SerialLink(device.path, baudrate=9600, timeout=0.02)
        driver = lms.Lms2xxDriver(link, variant=(180, 100), baud=38400)
        driver.start()
        scanner = lms.Lms2xxScanner(driver=driver, params=params)
        simulator = Simulator(scanner)
        simulator.set_target_realtime_rate(1.0)
        simulator.AdvanceTo(0.6)
        context = simulator.get_context()
        scan = scanner.GetOutputPort("scan").Eval(context)
        assert scan.frame >= 3 and scan.sweep_frame
        np.testing.assert_array_equal(scan.words, _words(181))
        np.testing.assert_array_equal(scan.angles, beam_angles(params))
        assert np.all(scan.beam_times <= scan.time) and np.all(np.diff(scan.pitch) >= 0)
        assert scanner.GetOutputPort("age").Eval(context)[0] < 0.2
        pitch_now = scanner.GetOutputPort("pitch").Eval(context)[0]
        assert np.radians(-5) <= pitch_now <= np.radians(30)     # the sweep profile
        driver.stop()
        link.close()


def test_a_power_cycle_is_seen_and_the_driver_starts_again():
    with Lms2xxEmulator(scan_words=_words) as device:
        link = SerialLink(device.path, baudrate=9600, timeout=0.02)
        driver = lms.Lms2xxDriver(link, variant=(180, 100), baud=38400)
        driver.start()
        _poll(driver, 0.3)
        device.power_on()            # back at 9600, values on request, and 0x90 sent
        _poll(driver, 0.2)
        assert driver.power_on_seen == 1 and driver.needs_restart
        driver.start()               # found again at 9600, and streaming at 38400
        assert device.streaming and device.baud == 38400 and not driver.needs_restart
        assert _poll(driver, 0.4)
        link.close()
