"""The hardware diagram's control-period jitter on the emulators (median and p99).

The navigation diagram on ``MakeStation(hardware=True)`` against the emulated robot
(six device emulators over ptys), in real time; a probe system records the wall
clock at each 50 Hz controller period; the jitter is how far each wall-clock
interval is from 20 ms.

    python benchmarks/bench_hw_jitter.py [--seconds 10]
"""

import argparse
import time

import numpy as np
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from mssr_drake.diagram import AddClosedLoop, ClosedLoop, make_simulator
from mssr_drake.hw.emulators.robot import EmulatedRobot
from mssr_drake.hw.station import stop
from mssr_drake.scenario import load_scenario

SCENARIO = ["world: arch_corridor", "initial_pose: {x: 0.0, y: 0.0, theta_deg: 90.0}",
            "goal_pose: {x: 0.0, y: 2.5, theta_deg: 90.0}",
            "controller: {position_tolerance: 0.05, heading_tolerance_deg: 3.0, "
            "final_alignment: true}",
            "scanner: {mode: fixed, fixed_pitch_deg: 0.0, field_of_view_deg: 180.0}",
            "ekf: {enabled: true}", "navigation: {enabled: true}"]


class WallClockProbe(LeafSystem):
    def __init__(self, period):
        LeafSystem.__init__(self)
        self.stamps = []
        self.DeclarePeriodicPublishEvent(period, 0.0,
                                         lambda context: self.stamps.append(time.perf_counter()))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    args = parser.parse_args()
    with EmulatedRobot(load_scenario(scenario_text=SCENARIO)) as robot:
        ports = "hardware: {" + ", ".join(f"{k}: '{v}'" for k, v in robot.ports().items()) + "}"
        scenario = load_scenario(scenario_text=SCENARIO + [ports])
        builder = DiagramBuilder()
        station, navigation, loggers = AddClosedLoop(builder, scenario, hardware=True)
        period = scenario.controller.update_period
        probe = builder.AddSystem(WallClockProbe(period))
        loop = ClosedLoop(diagram=builder.Build(), station=station, navigation=navigation,
                          loggers=loggers, hardware=True)
        simulator = make_simulator(scenario, loop, realtime=True)
        try:
            simulator.AdvanceTo(args.seconds)
        finally:
            stop(station)
    jitter = np.abs(np.diff(probe.stamps) - period) * 1e3
    print(f"{len(jitter)} control periods of {1e3 * period:.0f} ms over {args.seconds:g} s "
          f"(the navigation diagram on the six emulators, real time)")
    print(f"jitter: median {np.median(jitter):.2f} ms, p99 {np.percentile(jitter, 99):.2f} ms, "
          f"max {jitter.max():.2f} ms")


if __name__ == "__main__":
    main()
