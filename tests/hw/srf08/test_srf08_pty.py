"""The SRF08 ring's LeafSystem against the adapter emulator over a pseudo-terminal."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from mssr_drake.hw import srf08
from mssr_drake.hw.link import SerialLink
from mssr_drake.hw.srf08 import DEFAULT_ADDRESSES, Srf08Ring, Srf08RingDriver
from mssr_drake.hw.srf08.emulator import Srf08Emulator
from polling import advance_until, collect_until, poll_until

RANGES = {a: 0.5 + 0.25 * i for i, a in enumerate(DEFAULT_ADDRESSES)}


def test_the_ring_reads_every_ranger_in_turn():
    with Srf08Emulator(range_m=lambda a: RANGES[a] if a != 0xE4 else math.nan,
                       ranging_time=0.03) as device:
        link = SerialLink(device.path, baudrate=19200)
        ring = Srf08Ring(driver=Srf08RingDriver(link), ranging_period=0.04)
        simulator = Simulator(ring)
        simulator.set_target_realtime_rate(1.0)
        times = ring.GetOutputPort("times")           # every ranger read twice
        advance_until(simulator, lambda context: np.all(np.isfinite(times.Eval(context)))
                      and device.rangings >= 10)
        context = simulator.get_context()
        ranges = ring.GetOutputPort("ranges").Eval(context)
        times = ring.GetOutputPort("times").Eval(context)
        expected = [RANGES[a] if a != 0xE4 else math.nan for a in DEFAULT_ADDRESSES]
        np.testing.assert_allclose(ranges, expected, atol=0.005)   # whole cm; E4: no echo
        assert np.all(np.isfinite(times)) and device.rangings >= 10
        link.close()


def test_a_missing_ranger_reads_nan_and_is_counted():
    """The adapter answers a write to an address with no ranger 0x00 (no acknowledge): the
    driver reports that ranger missing (its reads, the bus's 0xFF, are not ranges), counts
    it, and reads the others right. Step by step, each step's answers awaited (the ring's
    own pacing is the test above); then the ring's outputs for such a driver."""
    present = DEFAULT_ADDRESSES[:4]                   # 0xE8 is not fitted
    with Srf08Emulator(range_m=lambda a: RANGES[a], ranging_time=0.0,
                       present=present) as device:
        link = SerialLink(device.path, baudrate=19200)
        driver = Srf08RingDriver(link)
        seen = {}
        for _ in range(12):
            driver.step()
            for k, r in collect_until(driver.poll, lambda got: not driver.pending, step=0.005):
                seen.setdefault(k, []).append(r)
            assert not driver.pending
        link.close()
    for k, address in enumerate(present):
        np.testing.assert_allclose([r for r in seen[k] if r is not None], RANGES[address],
                                   atol=0.005)
    assert set(seen[4]) == {None} and driver.unanswered == [0, 0, 0, 0, 2]   # fired twice

    class Missing:                       # the ring over a driver that reports ranger 1 missing
        addresses, unanswered = [0xE0, 0xE2], [0, 2]
        waited = timeouts = 0
        answers = [[(0, 1.5), (1, 2.0)], [(1, None)]]

        def step(self):
            pass

        def poll(self):
            return self.answers.pop(0) if self.answers else []

    ring = Srf08Ring(driver=Missing(), ranging_period=0.065, startup=False)
    context = ring.CreateDefaultContext()
    Simulator(ring, context).AdvanceTo(0.065 * 2 + 0.01)
    ranges = ring.GetOutputPort("ranges").Eval(context)
    assert ranges[0] == 1.5 and math.isnan(ranges[1])          # not its stale 2.0
    counters = ring.counters()
    assert counters["implausible"] == 0 and counters["missing"] == {"0xE2": 2}


def test_the_adapter_is_opened_at_8n2():
    """The USB-I2C adapter's framing is 8N2: the station's link, and `mssr hw probe`'s, set
    two stop bits on the tty (read back from the terminal's settings)."""
    from mssr_drake.hw.srf08 import PROBE, STOPBITS

    assert STOPBITS == 2 and PROBE.stopbits == 2
    with Srf08Emulator() as device:
        link = SerialLink(device.path, baudrate=19200, stopbits=PROBE.stopbits)
        assert link.open()
        assert device.host_stopbits() == 2 and device.host_baud() == 19200
        link.close()
        link = SerialLink(device.path, baudrate=19200)
        assert link.open() and device.host_stopbits() == 1     # (the others' 8N1)
        link.close()


def test_a_late_answer_is_waited_for_not_taken_for_the_next_rangers():
    """The adapter slow to answer (its answers held back longer than a ranging period): the
    ring waits for them instead of sending more, so each range is its own ranger's; an
    adapter that stops answering is given up after ANSWER_TIMEOUT and the ring goes on."""
    import threading
    import time

    from mssr_drake.hw.srf08 import ANSWER_TIMEOUT

    with Srf08Emulator(range_m=lambda a: RANGES[a], ranging_time=0.0) as device:
        send, queue = device.send, []
        lock, stop = threading.Condition(), threading.Event()

        def late(data):                        # every answer 60 ms late (> the 40 ms period)
            with lock:
                queue.append((time.monotonic() + 0.06, data))
                lock.notify()

        def sender():                          # in order, as the adapter sends
            while not stop.is_set():
                with lock:
                    while not queue and not stop.is_set():
                        lock.wait(0.05)
                    item = queue.pop(0) if queue else None
                if item is not None:
                    time.sleep(max(0.0, item[0] - time.monotonic()))
                    send(item[1])

        worker = threading.Thread(target=sender, daemon=True)
        worker.start()
        device.send = late
        link = SerialLink(device.path, baudrate=19200)
        ring = Srf08Ring(driver=Srf08RingDriver(link), ranging_period=0.04)
        simulator = Simulator(ring)
        simulator.set_target_realtime_rate(1.0)
        times = ring.GetOutputPort("times")
        advance_until(simulator, lambda context: np.all(np.isfinite(times.Eval(context)))
                      and ring.counters()["waited"] > 0)
        ranges = ring.GetOutputPort("ranges").Eval(simulator.get_context())
        np.testing.assert_allclose(ranges, [RANGES[a] for a in DEFAULT_ADDRESSES], atol=0.005)
        assert ring.counters()["waited"] > 0
        device.send = lambda data: None         # the adapter goes silent
        simulator.AdvanceTo(simulator.get_context().get_time() + 3 * ANSWER_TIMEOUT)
        advance_until(simulator, lambda context: ring.counters()["timeouts"] >= 1)
        assert ring.counters()["timeouts"] >= 1
        stop.set()
        worker.join()
        link.close()


def _step_until_answered(driver, steps):
    """``steps`` steps, each one's answers awaited; what poll() gave."""
    seen = []
    for _ in range(steps):
        driver.step()
        seen += collect_until(driver.poll, lambda got: not driver.pending, step=0.005)
        assert not driver.pending
    return seen


def test_the_start_up_reads_the_revisions_and_restores_the_range_register():
    """A previous process left E2's range register at 24 (≈ 1 m) and its gain low: the
    ring's start-up writes the power-up gain and range register back and reads each
    sonar's revision (None for the one not fitted), in the ring's counters."""
    present = DEFAULT_ADDRESSES[:4]
    with Srf08Emulator(range_m=lambda a: 3.0, ranging_time=0.0, present=present) as device:
        device.sonars[0xE2].range_register, device.sonars[0xE2].gain = 24, 5
        link = SerialLink(device.path, baudrate=19200, stopbits=2)
        ring = Srf08Ring(driver=Srf08RingDriver(link), ranging_period=0.065)
        driver = ring.driver
        _step_until_answered(driver, 1)                   # the start-up
        assert driver.startups == 1 and driver.revisions == [10, 10, 10, 10, None]
        assert device.sonars[0xE2].range_register == 255 and device.sonars[0xE2].gain == 31
        seen = _step_until_answered(driver, 6)
        assert (1, 3.0) in seen                           # 3 m: beyond the old 1 m reach
        counters = ring.counters()
        assert counters["revisions"] == {"0xE0": 10, "0xE2": 10, "0xE4": 10, "0xE6": 10,
                                         "0xE8": None}
        assert counters["startups"] == 1
        link.close()


def test_a_ranger_read_while_ranging_is_busy_not_a_range():
    """Read before its ranging is over, a sonar does not answer (the bus reads 0xFF 0xFF):
    counted busy, never a range (and never implausible)."""
    with Srf08Emulator(range_m=lambda a: 2.0, ranging_time=1.0) as device:
        link = SerialLink(device.path, baudrate=19200, stopbits=2)
        driver = Srf08RingDriver(link, addresses=[0xE0, 0xE2])
        seen = _step_until_answered(driver, 3)
        assert driver.busy >= 1 and all(r is None or r <= 11.01 for _, r in seen)
        assert not [r for _, r in seen if r is not None]
        assert device.rangings >= 1
        link.close()


def test_the_start_up_is_redone_after_the_link_returns():
    with Srf08Emulator(range_m=lambda a: 1.0, ranging_time=0.0) as device:
        link = SerialLink(device.path, baudrate=19200, stopbits=2, reconnect_period=0.05)
        driver = Srf08RingDriver(link)
        driver.request_startup()
        _step_until_answered(driver, 3)
        assert driver.startups == 1
        link.port.close()                                 # unplugged: the next read fails
        import time

        poll_until(lambda: (driver.poll(), link.failures)[-1], clock=link.clock)
        time.sleep(0.1)
        _step_until_answered(driver, 2)
        assert link.failures >= 1 and driver.startups == 2
        assert driver.revisions == [10] * 5
        link.close()


def test_the_range_register_sets_the_plausibility_limit():
    from mssr_drake.hw.srf08 import MAX_RANGE_M

    assert Srf08RingDriver(None).max_range_m == MAX_RANGE_M
    assert Srf08RingDriver(None, range_register=24).max_range_m == pytest.approx(1.08)


# --- docs/devices.md §5, "Worked bytes", byte for byte: our codec (moved from
# test_srf08_client.py, whose client sends the same bytes to the emulator)


def test_the_codec_makes_the_worked_bytes_of_devices_md():
    assert srf08.start_ranging(0xE2) == bytes.fromhex("55 E2 00 01 51")
    assert srf08.read_range(0xE2) == bytes.fromhex("55 E3 02 02")
    assert srf08.read_registers(0xE0, 0, 4) == bytes.fromhex("55 E1 00 04")
    assert srf08.write_registers(0x00, 0, b"\x51") == bytes.fromhex("55 00 00 01 51")
    assert srf08.write_registers(0xE0, 2, bytes([24])) == bytes.fromhex("55 E0 02 01 18")
    assert srf08.change_address(0xE0, 0xF2) == [bytes.fromhex(f"55 E0 00 01 {b}")
                                               for b in ("A0", "AA", "A5", "F2")]
    assert srf08.max_range_m(24) == pytest.approx(1.075) and srf08.range_register_for(1.0) == 23
    assert srf08.max_range_m(255) == pytest.approx(11.008)
