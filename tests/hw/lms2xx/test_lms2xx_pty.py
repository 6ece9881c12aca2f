"""The LMS 2xx driver against its emulator over a real pseudo-terminal."""

import contextlib
import time

import numpy as np
import pytest

from mssr_drake.hw import lms2xx as lms
from mssr_drake.hw.link import SerialLink
from mssr_drake.hw.lms2xx.emulator import Lms2xxEmulator
from polling import DEADLINE, advance_until, collect_until


def _words(n):
    return (np.arange(n, dtype=np.uint16) * 7 + 500) | (np.uint16(3) << 13)


def _poll(driver, until=None):
    """The scans the driver reads until ``until(scans so far)`` holds (polled, on the link's
    clock): by default, or given seconds (a fixed window, as this took once), until one came."""
    if until is None or isinstance(until, (int, float)):
        until = lambda scans: len(scans) >= 1  # noqa: E731
    return collect_until(driver.poll, until, clock=driver.link.clock)


@pytest.mark.parametrize("power_on_baud", [9600, 38400, 500000])
def test_start_up_finds_the_rate_sets_the_variant_raises_the_rate_and_streams(power_on_baud):
    with Lms2xxEmulator(scan_words=_words) as device:
        device.baud = power_on_baud
        link = SerialLink(device.path, baudrate=9600, timeout=0.02)
        driver = lms.Lms2xxDriver(link, variant=(100, 50), baud=38400)
        driver.start()
        assert device.baud == 38400 and device.variant == (100, 50) and device.streaming
        assert driver.type_string.startswith("LMS211")
        scans = _poll(driver, lambda scans: len(scans) >= 3)
        driver.stop()
        link.close()
    assert len(scans) >= 3                              # ~10 scans/s at 38400 baud
    for s in scans:
        np.testing.assert_array_equal(s.words, _words(201))
        assert s.unit == lms.UNIT_MM and np.all(s.flags() == 3)


def test_an_lms200_of_the_older_firmware_with_a_32_byte_configuration_is_set_up():
    """Its 74h configuration is 32 bytes, not 34: read at its length, written back at it
    (as several open drivers write 32 bytes to an LMS 200)."""
    with Lms2xxEmulator(scan_words=_words, type_string="LMS200;30106", unit=lms.UNIT_CM,
                        config_length=32) as device:
        device.baud = 9600
        link = SerialLink(device.path, baudrate=9600, timeout=0.02)
        driver = lms.Lms2xxDriver(link, variant=(180, 100), baud=38400)
        driver.start()
        assert len(driver.config) == 32 and device.config == driver.config
        assert device.eeprom_writes == 1 and device.config[6] == lms.UNIT_MM   # (cm -> mm)
        scans = _poll(driver, 0.6)
        driver.stop()
        link.close()
    assert scans and scans[0].unit == lms.UNIT_MM
    with pytest.raises(lms.LmsProtocolError, match="32 or 34"):
        lms.configured(bytes(33), unit=lms.UNIT_MM, measuring_mode=0)


def test_garbage_on_the_line_costs_no_scan_after_it():
    with Lms2xxEmulator(scan_words=_words) as device:
        link = SerialLink(device.path, baudrate=9600, timeout=0.02)
        driver = lms.Lms2xxDriver(link, variant=(180, 100), baud=38400)
        driver.start()
        _poll(driver)
        before = driver.scans
        rng = np.random.default_rng(1)
        device.garbage = bytes([0x02, 0x80, 0xFF, 0x03]) + rng.integers(0, 256, 300,
                                                                        dtype=np.uint8).tobytes()
        scans = _poll(driver, lambda scans: scans and driver.scans > before
                      and driver.stream.counters.bytes_skipped >= 300)
        link.close()
    assert driver.scans > before and scans
    assert all(np.array_equal(s.words, _words(181)) for s in scans)
    assert driver.stream.counters.bytes_skipped >= 300


def test_no_scanner_on_the_line_is_a_clear_error():
    with Lms2xxEmulator() as device:
        device.powered = False                # switched off: deaf and mute
        link = SerialLink(device.path, baudrate=9600, timeout=0.02)
        with pytest.raises(lms.LmsProtocolError, match="no answer"):
            lms.Lms2xxDriver(link, reply_timeout=0.1).start()
        link.close()



def test_a_refused_mode_change_names_a_wrong_password_or_an_lms_fault():
    """A0 01: wrong password, A0 02: a fault in the LMS (GearBox sickdefines.h, Robotics
    Library SickLms200.cpp, ARIA ArLMS2xx.cpp)."""
    with Lms2xxEmulator() as device:
        link = SerialLink(device.path, baudrate=9600, timeout=0.02)
        driver = lms.Lms2xxDriver(link, baud=9600)
        assert driver.detect_baud() == 9600
        with pytest.raises(lms.LmsProtocolError,
                           match=r"installation mode: not switched \(A0 01: wrong password\)"):
            driver._mode(lms.MODE_INSTALLATION, "installation mode", b"SICK_LMT")
        device.fault = True
        with pytest.raises(lms.LmsProtocolError,
                           match=r"values on request: not switched \(A0 02: LMS fault\)"):
            driver.start()
        link.close()


def test_the_scanner_system_makes_laser_scans_like_the_simulated_one():
    from mssr_drake.lms import beam_angles
    from mssr_drake.scenario import LaserScannerParams

    params = LaserScannerParams(field_of_view_deg=180.0, mode="sweep", sweep_start_time=0.0)
    with _streaming_scanner(params) as (device, driver, scanner, simulator):
        advance_until(simulator, lambda context: scanner.GetOutputPort("scan").Eval(
            context).frame >= 3)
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


def test_a_power_cycle_at_the_kept_rate_is_seen_and_the_driver_starts_again():
    with Lms2xxEmulator(scan_words=_words) as device:
        link = SerialLink(device.path, baudrate=9600, timeout=0.02)
        driver = lms.Lms2xxDriver(link, variant=(180, 100), baud=38400)
        driver.start()
        _poll(driver)
        device.power_on_baud = 0x01  # 66 01: the rate set is kept over a power cycle
        device.power_on()            # values on request, and 0x90 sent at 38400
        _poll(driver, lambda scans: driver.power_on_seen >= 1)
        assert driver.power_on_seen == 1 and driver.needs_restart
        driver.start()               # found again at once, and streaming
        assert device.streaming and device.baud == 38400 and not driver.needs_restart
        assert driver.config_writes == device.eeprom_writes == 1    # the EEPROM kept it
        assert _poll(driver)
        link.close()


@contextlib.contextmanager
def _streaming_scanner(params=None):
    """An emulated LMS streaming at 38400 behind an Lms2xxScanner (``params``: 180°,
    continuous) in a real-time simulator: (device, driver, scanner, simulator)."""
    from pydrake.systems.analysis import Simulator

    from mssr_drake.scenario import LaserScannerParams

    params = params or LaserScannerParams(field_of_view_deg=180.0, mode="continuous")
    with Lms2xxEmulator(scan_words=_words) as device:
        link = SerialLink(device.path, baudrate=9600, timeout=0.02)
        driver = lms.Lms2xxDriver(link, variant=(180, 100), baud=38400)
        driver.start()
        scanner = lms.Lms2xxScanner(driver=driver, params=params)
        simulator = Simulator(scanner)
        simulator.set_target_realtime_rate(1.0)
        try:
            yield device, driver, scanner, simulator
        finally:
            link.close()


def test_a_scanner_back_at_9600_baud_is_started_again_by_the_scanner_system():
    """A power cycle puts the scanner back at 9600: its 0x90 is garbage at 38400, and
    then nothing comes. The system sees bytes that parse as nothing and no scan for a
    second, and runs the start-up again."""
    with _streaming_scanner() as (device, driver, scanner, simulator):
        simulator.AdvanceTo(0.5)
        device.power_on()
        assert device.baud == 9600 and not device.streaming
        advance_until(simulator, lambda context: device.streaming and device.baud == 38400,
                      step=0.2)
        assert device.streaming and device.baud == 38400, "not started again"
        # and its frames come again (polled: on a loaded machine the first one after the
        # start-up took more than a fixed half second)
        frame = scanner.GetOutputPort("scan").Eval(simulator.get_context()).frame
        advance_until(simulator, lambda context: scanner.GetOutputPort("scan").Eval(
            context).frame > frame, step=0.1)
        assert scanner.GetOutputPort("scan").Eval(simulator.get_context()).frame > frame
        assert driver.power_on_seen == 0             # (its 0x90 never read as one)


def test_a_scanner_that_goes_quiet_is_not_restarted():
    with _streaming_scanner() as (device, driver, scanner, simulator):
        simulator.AdvanceTo(0.3)
        device.streaming = False
        received = dict(device.received)
        simulator.AdvanceTo(2.0)
        assert device.received == received           # nothing sent to it
        assert scanner.GetOutputPort("age").Eval(simulator.get_context())[0] > 1.0


def test_a_start_up_mid_run_replays_read_for_read(tmp_path):
    """A restart's start-up goes through the recording: replayed (the recorded reads in
    call order, their times the link's), it makes the same requests, waits as long in
    reads, and the scans after it come out at the same polls."""
    from mssr_drake.hw.record import Recorder, RecordingLink, ReplayLink, read_recording

    recorder = Recorder(tmp_path / "lms.rec")
    with Lms2xxEmulator(scan_words=_words) as device:
        device.baud = 38400                  # found at 38400 …
        link = SerialLink(device.path, baudrate=9600, timeout=0.02)
        live = lms.Lms2xxDriver(RecordingLink(link, recorder, 0), variant=(180, 100),
                                baud=19200)  # … after 19200 times out: a wait replayed
        live.start()
        live_polls = []
        deadline = time.monotonic() + DEADLINE     # 30 polls, and on until a scan came
        while len(live_polls) < 30 or (not any(live_polls) and time.monotonic() < deadline):
            live_polls.append([s.words.tolist() for s in live.poll()])
            time.sleep(0.01)
        link.close()
    recorder.close()
    replay = lms.Lms2xxDriver(ReplayLink(read_recording(tmp_path / "lms.rec"), 0),
                              variant=(180, 100), baud=19200)
    replay.start()
    assert (replay.type_string, replay.config, replay.status) == \
        (live.type_string, live.config, live.status)
    assert [[s.words.tolist() for s in replay.poll()] for _ in live_polls] == live_polls
    assert sum(map(len, live_polls)) >= 1
