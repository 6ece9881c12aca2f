"""Faults on the base's line: a corrupted count, a controller reset. No crash, errors
counted, the wheel speeds never jump."""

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
