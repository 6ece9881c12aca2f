"""Faults on the LMS line: byte errors and truncated frames. No crash, errors counted,
resynchronised at the next good frame."""


import numpy as np

from mssr_drake.hw import lms2xx as lms
from mssr_drake.hw.link import SerialLink
from mssr_drake.hw.lms2xx.emulator import Lms2xxEmulator
from polling import collect_until


def _words(n):
    return np.arange(n, dtype=np.uint16) + 1000


def test_lms_stream_survives_byte_errors_and_truncation():
    with Lms2xxEmulator(scan_words=_words) as device:
        link = SerialLink(device.path, baudrate=9600, timeout=0.02)
        driver = lms.Lms2xxDriver(link, variant=(180, 100), baud=38400)
        driver.start()
        device.byte_error_rate = 1e-3          # ~0.3 errors per 372-byte scan
        device.truncate_probability = 0.1
        sent_before = device.sent_scans
        c = driver.stream.counters
        scans = collect_until(driver.poll, lambda s: len(s) >= 10 and device.corrupted_bytes > 0
                              and device.truncated > 0 and c.bad_crc + c.bytes_skipped > 0,
                              clock=link.clock)
        sent = device.sent_scans - sent_before
        link.close()
    assert device.corrupted_bytes > 0 and device.truncated > 0
    assert all(np.array_equal(s.words, _words(181)) for s in scans)   # never a wrong scan
    c = driver.stream.counters
    assert c.bad_crc + c.bytes_skipped > 0                           # the errors, counted
    # each fault costs its own frame (and a truncated one, the next's head at most)
    lost = sent - len(scans)
    assert lost <= 2 * (device.truncated + device.corrupted_bytes) + 1
