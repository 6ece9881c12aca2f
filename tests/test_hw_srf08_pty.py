"""The SRF08 ring's LeafSystem against the adapter emulator over a pseudo-terminal."""

import math

import numpy as np
from pydrake.systems.analysis import Simulator

from mssr_drake.hw.emulators.srf08 import Srf08Emulator
from mssr_drake.hw.link import SerialLink
from mssr_drake.hw.srf08 import DEFAULT_ADDRESSES, Srf08Ring, Srf08RingDriver

RANGES = {a: 0.5 + 0.25 * i for i, a in enumerate(DEFAULT_ADDRESSES)}


def test_the_ring_reads_every_ranger_in_turn():
    with Srf08Emulator(range_m=lambda a: RANGES[a] if a != 0xE4 else math.nan,
                       ranging_time=0.03) as device:
        link = SerialLink(device.path, baudrate=19200)
        ring = Srf08Ring(driver=Srf08RingDriver(link), ranging_period=0.04)
        simulator = Simulator(ring)
        simulator.set_target_realtime_rate(1.0)
        simulator.AdvanceTo(0.5)                      # 12 steps: every ranger read twice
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
    import time

    present = DEFAULT_ADDRESSES[:4]                   # 0xE8 is not fitted
    with Srf08Emulator(range_m=lambda a: RANGES[a], ranging_time=0.0,
                       present=present) as device:
        link = SerialLink(device.path, baudrate=19200)
        driver = Srf08RingDriver(link)
        seen = {}
        for _ in range(12):
            driver.step()
            deadline = time.monotonic() + 1.0
            while driver.pending and time.monotonic() < deadline:
                for k, r in driver.poll():
                    seen.setdefault(k, []).append(r)
                time.sleep(0.005)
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

    ring = Srf08Ring(driver=Missing(), ranging_period=0.065)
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
        simulator.AdvanceTo(1.5)
        ranges = ring.GetOutputPort("ranges").Eval(simulator.get_context())
        np.testing.assert_allclose(ranges, [RANGES[a] for a in DEFAULT_ADDRESSES], atol=0.005)
        assert ring.counters()["waited"] > 0
        device.send = lambda data: None         # the adapter goes silent
        simulator.AdvanceTo(1.5 + 3 * ANSWER_TIMEOUT)
        assert ring.counters()["timeouts"] >= 1
        stop.set()
        worker.join()
        link.close()
