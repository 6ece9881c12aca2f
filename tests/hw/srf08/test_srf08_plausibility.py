"""Corrupted sonar data never reaches the estimate: a range beyond the SRF08's is no
reading, and is counted (issue 12, part 5)."""

import numpy as np


def test_sonar_ranges_beyond_the_srf08s_are_not_readings():
    from mssr_drake.hw.srf08 import Srf08Ring

    class Driver:
        addresses = [0xE0, 0xE2]
        unanswered = [0, 0]
        waited = timeouts = 0
        answers = [[(0, 1.5), (1, 2.0)], [(0, 655.35)], [(1, float("nan"))]]

        def step(self):
            pass

        def poll(self):
            return self.answers.pop(0) if self.answers else []

    ring = Srf08Ring(driver=Driver(), ranging_period=0.065)
    context = ring.CreateDefaultContext()
    from pydrake.systems.analysis import Simulator
    simulator = Simulator(ring, context)
    simulator.AdvanceTo(0.065 * 3 + 0.01)
    ranges = ring.GetOutputPort("ranges").Eval(context)
    assert ranges[0] == 1.5 and np.isnan(ranges[1])      # 655.35 m dropped; NaN: no echo
    assert ring.counters()["implausible"] == 1 and ring.counters()["missing"] == {}
