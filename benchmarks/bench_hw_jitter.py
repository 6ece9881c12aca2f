"""The hardware diagram's control-period jitter and lateness on the emulators.

The navigation diagram on ``MakeStation(hardware=True)`` against the emulated robot
(six device emulators over ptys), in real time; a probe system records the wall
clock at each 50 Hz controller period. The jitter is how far each wall-clock interval
is from 20 ms; the lateness how far each period's stamp is after its time on Drake's own
real-time schedule (the loop's start + its simulated time; negative: early): one period
late or more is a period lost.

- ``--emulators process`` (the default): the emulated robot in a process of its own
  (``mssr hw emulate robot``), as the real devices are outside the control process;
  ``thread``: its threads in this process (they share its interpreter lock);
- ``--priority auto`` (the default): the loop as ``mssr hw run --realtime-priority`` runs it
  (:class:`mssr_drake.realtime.RealTimeLoop`: the compiled kernels loaded before, the
  set-up's garbage frozen, a 0.5 ms switch interval, a real-time priority where it may have
  one); ``none``: as it ran before, none of it;
- ``--stall-probe`` (the default; ``--no-stall-probe``): beside the loop, a process of its
  own at the loop's priority that only sleeps 1 ms at a time (cyclictest's idea) records
  each wake-up 4 ms or more after its time: a stall of the machine itself (the hypervisor,
  the kernel), not of the loop's work. A late period that falls on one is counted apart.

    python benchmarks/bench_hw_jitter.py [--seconds 10] [--emulators process|thread]
        [--priority auto|none] [--no-stall-probe]

Goal (issue 26): over 10 minutes beside two busy processes, p99 lateness <= 2 ms and no
period one period late.
"""

import argparse
import ast
import subprocess
import sys
import time
from contextlib import nullcontext

import numpy as np
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from mssr_drake.diagram import AddClosedLoop, ClosedLoop, make_simulator
from mssr_drake.hw.emulators.robot import EmulatedRobot
from mssr_drake.hw.station import stop
from mssr_drake.realtime import REALTIME_PRIORITY, RealTimeLoop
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
        self.stamps, self.times = [], []
        self.DeclarePeriodicPublishEvent(period, 0.0, self._stamp)

    def _stamp(self, context):
        self.stamps.append(time.perf_counter())
        self.times.append(context.get_time())


class _EmulatorProcess:
    """``mssr hw emulate robot`` in a process of its own: its hardware keys, then stopped."""

    def __enter__(self):
        self.process = subprocess.Popen(
            [sys.executable, "-m", "mssr_drake.cli", "hw", "emulate", "robot",
             *[a for item in SCENARIO for a in ("--set", item)]],
            stdout=subprocess.PIPE, text=True)
        self.keys = self.process.stdout.readline().strip()
        if not self.keys.startswith("hardware:"):
            raise RuntimeError(f"mssr hw emulate robot printed {self.keys!r}")
        return self

    def __exit__(self, *exc):
        self.process.terminate()
        self.process.wait(10)


#: The stall probe: a process that sleeps SLEEP at a time and records every wake-up STALL or
#: more after its time ((its start, its length) in seconds on the shared monotonic clock).
STALL_PROBE = '''
import os, select, sys, time
sleep, stall, priority = 0.001, 0.004, int(sys.argv[1])
if priority:
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError:
        pass
print("ready", flush=True)
stalls, last = [], time.perf_counter()
while True:
    if select.select([sys.stdin], [], [], sleep)[0]:
        break                                   # (told to stop: its stdin closed)
    now = time.perf_counter()
    if now - last >= sleep + stall:
        stalls.append((last, now - last))
    last = now
print(repr(stalls), flush=True)
'''


class _StallProbe:
    """STALL_PROBE in a process of its own at ``priority`` (0: none); ``stalls``: (start,
    length) of each, after the ``with`` block."""

    def __init__(self, priority: int):
        self.priority, self.stalls = priority, []

    def __enter__(self):
        self.process = subprocess.Popen([sys.executable, "-c", STALL_PROBE, str(self.priority)],
                                        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        self.process.stdout.readline()
        return self

    def __exit__(self, *exc):
        self.process.stdin.close()
        self.stalls = ast.literal_eval(self.process.stdout.readline() or "[]")
        self.process.wait(10)


class _EmulatorThreads:
    def __enter__(self):
        self.robot = EmulatedRobot(load_scenario(scenario_text=SCENARIO)).start()
        self.keys = "hardware: {" + ", ".join(f"{k}: '{v}'" for k, v in
                                              self.robot.ports().items()) + "}"
        return self

    def __exit__(self, *exc):
        self.robot.close()


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--emulators", choices=["process", "thread"], default="process")
    parser.add_argument("--priority", choices=["auto", "none"], default="auto")
    parser.add_argument("--stall-probe", action=argparse.BooleanOptionalAction, default=True,
                        help="a process beside the loop that records the machine's own stalls")
    args = parser.parse_args()
    emulators = _EmulatorProcess() if args.emulators == "process" else _EmulatorThreads()
    with emulators:
        scenario = load_scenario(scenario_text=SCENARIO + [emulators.keys])
        builder = DiagramBuilder()
        station, navigation, loggers = AddClosedLoop(builder, scenario, hardware=True)
        period = scenario.controller.update_period
        probe = builder.AddSystem(WallClockProbe(period))
        loop = ClosedLoop(diagram=builder.Build(), station=station, navigation=navigation,
                          loggers=loggers, hardware=True)
        simulator = make_simulator(scenario, loop, realtime=True)
        simulator.clear_monitor()     # (at the goal it stands, the loop running: --seconds)
        # (as mssr hw run --realtime-priority runs, or as it ran before: none of it)
        pacing = RealTimeLoop(priority=True) if args.priority == "auto" else nullcontext()
        probing = (_StallProbe(REALTIME_PRIORITY if args.priority == "auto" else 0)
                   if args.stall_probe else nullcontext())
        try:
            with probing, pacing:
                simulator.ResetStatistics()       # (the real-time schedule starts now)
                start = time.perf_counter()
                simulator.AdvanceTo(args.seconds)
        finally:
            stop(station)
        got = pacing.got if args.priority == "auto" else "none (asked)"
    stamps = np.asarray(probe.stamps)
    # (each period is due at the schedule's start + its simulated time; one stamped before
    # the loop started, at the simulator's initialisation, is left out)
    times = np.asarray(probe.times)
    looped = stamps >= start
    late = (stamps[looped] - (start + times[looped])) * 1e3
    jitter = np.abs(np.diff(stamps[looped]) - period) * 1e3
    print(f"{len(jitter)} control periods of {1e3 * period:.0f} ms over {args.seconds:g} s "
          f"(the navigation diagram on the six emulators, real time; emulators: "
          f"{args.emulators}; priority: {got})")
    print(f"jitter: median {np.median(jitter):.2f} ms, p99 {np.percentile(jitter, 99):.2f} ms, "
          f"max {jitter.max():.2f} ms")
    lost = int(np.count_nonzero(late >= 1e3 * period))
    print(f"lateness: median {np.median(late):.2f} ms, p99 {np.percentile(late, 99):.2f} ms, "
          f"(earliest {late.min():.2f}), "
          f"max {late.max():.2f} ms; periods one period late or more: {lost} (goal: p99 <= 2 "
          f"ms and none: {'met' if np.percentile(late, 99) <= 2 and not lost else 'NOT met'})")
    if args.stall_probe:
        stalls = [(t, g) for t, g in probing.stalls if start <= t <= stamps[-1]]
        # (a late period whose lateness began within a stall of the probe: the machine's)
        due = start + times[looped]
        on_stall = [bool(any(t - period <= d and d <= t + g for t, g in stalls))
                    for d in due[late >= 1e3 * period]]
        print(f"the machine's own stalls (the probe's wake-ups >= 4 ms late, in the loop): "
              f"{len(stalls)}, the longest {1e3 * max((g for _, g in stalls), default=0):.1f} "
              f"ms; of the periods one period late, {sum(on_stall)} fell on one")


if __name__ == "__main__":
    main()
