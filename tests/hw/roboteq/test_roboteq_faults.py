"""Faults on the line: byte errors, truncated frames, garbage, silence. No crash, errors
counted, resynchronised at the next good frame, readings back when the device is."""

import time

import numpy as np

from mssr_drake.hw import lms2xx as lms
from mssr_drake.hw.hmr3000 import Hmr3000Driver
from mssr_drake.hw.hmr3000.emulator import Hmr3000Emulator
from mssr_drake.hw.link import SerialLink
from mssr_drake.hw.lms2xx.emulator import Lms2xxEmulator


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
        scans = []
        deadline = time.monotonic() + 1.5
        while time.monotonic() < deadline:
            scans += driver.poll()
            time.sleep(0.01)
        sent = device.sent_scans - sent_before
        link.close()
    assert device.corrupted_bytes > 0 and device.truncated > 0
    assert all(np.array_equal(s.words, _words(181)) for s in scans)   # never a wrong scan
    c = driver.stream.counters
    assert c.bad_crc + c.bytes_skipped > 0                           # the errors, counted
    # each fault costs its own frame (and a truncated one, the next's head at most)
    lost = sent - len(scans)
    assert lost <= 2 * (device.truncated + device.corrupted_bytes) + 1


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


class _ScriptedRoboteq:
    """A Roboteq driver stand-in: ?C answers from a script, one per control period."""

    cpr = 8192

    def __init__(self, counts):
        self.counts, self.k = counts, 0

    def start(self, watchdog_ms):
        pass

    def command(self, right, left):
        pass

    def stop(self):
        pass

    def poll(self, now):
        if self.k >= len(self.counts):
            return None
        right, left = self.counts[self.k]
        self.k += 1
        return now, right, left, now


def _run_base(counts, period=0.02):
    import math

    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

    from mssr_drake.hw.roboteq import RoboteqBase

    builder = DiagramBuilder()
    base = builder.AddSystem(RoboteqBase(driver=_ScriptedRoboteq(counts), period=period,
                                         max_wheel_speed=15.0))
    zero = builder.AddSystem(ConstantVectorSource([0.0, 0.0]))
    builder.Connect(zero.get_output_port(), base.GetInputPort("wheel_speed_command"))
    log = LogVectorOutput(base.GetOutputPort("wheel_speed_measured"), builder, period)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(period * (len(counts) + 2))
    speeds = log.FindLog(simulator.get_context()).data()
    return base, speeds, 2 * math.pi / 8192


def test_one_corrupted_count_never_reaches_the_wheel_speed():
    """``C=91020:1030`` for ``C=1020:1030`` (one digit): dropped and counted; the speeds
    hold at the true 5 rad/s; and a counter beyond 32 bits likewise."""
    import numpy as np

    step = round(5.0 * 0.02 / (2 * np.pi / 8192))          # counts per period at 5 rad/s
    counts = [(k * step, k * step) for k in range(30)]
    counts[10] = (int(str(counts[10][0])[:1] + "9" + str(counts[10][0])[1:]), counts[10][1])
    counts[20] = (10**20, counts[20][1])                    # a 100-digit count, as it were
    base, speeds, _ = _run_base(counts)
    assert base.implausible == 2
    assert np.max(np.abs(speeds)) < 5.2                     # never the 3451 rad/s spike
    np.testing.assert_allclose(speeds[:, 3:30], 5.0, rtol=0.02)


def test_a_reset_controller_becomes_the_new_reference():
    import numpy as np

    step = 130
    counts = [(k * step, k * step) for k in range(10)] + \
        [(k * step, k * step) for k in range(20)]           # the counters restart at 0
    base, speeds, scale = _run_base(counts)
    assert 1 <= base.implausible <= 5
    assert np.max(np.abs(speeds)) <= 15.0                   # never beyond the bound
    np.testing.assert_allclose(speeds[:, -3:], step * scale / 0.02, rtol=0.02)
