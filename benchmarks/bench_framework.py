"""Benchmark: what Drake's Simulator itself costs the arch corridor's closed loop.

Two measurements, in one run, one core:

- per event: a diagram of N systems of which one has a periodic event (a publish, a
  discrete update, an unrestricted update), its callback empty, 2000 events: the
  microseconds an event takes, by kind and by N;
- the arch run with nothing in its events: the `fig13_arch` diagram as it is built, each
  periodic event its Python systems declare given a callback that does nothing (the
  plant, the noise sources, the loggers and their events as they are), run for as long
  as the run went — against the run itself, in interleaved rounds (the best of each).

What the empty diagram takes is what no work in the systems' callbacks can remove: the
floor of issue 26's arch corridor goal (``bench_navigation.py``: ours at least 1.5x
IR-SIM).

    python benchmarks/bench_framework.py [--rounds 3]
"""

import argparse
import os
import time

os.environ.setdefault("MPLBACKEND", "Agg")

from pydrake.common.value import Value  # noqa: E402
from pydrake.systems.analysis import Simulator  # noqa: E402
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem  # noqa: E402

#: The periodic event declarations of LeafSystem, by kind.
KINDS = {"publish": "DeclarePeriodicPublishEvent",
         "discrete": "DeclarePeriodicDiscreteUpdateEvent",
         "unrestricted": "DeclarePeriodicUnrestrictedUpdateEvent"}


class Small:
    """An abstract state's value, copied as the systems' states are (by hand)."""

    def __deepcopy__(self, memo):
        return Small()


class Empty(LeafSystem):
    """A system with state of ``kind``'s sort and one periodic event of it (None: no event),
    its callback empty."""

    def __init__(self, kind: str | None, period: float = 1.0, offset: float = 0.0,
                 stateful: bool = True):
        LeafSystem.__init__(self)
        if kind == "unrestricted":
            self.DeclareAbstractState(Value(Small()))
            self.DeclarePeriodicUnrestrictedUpdateEvent(period, offset, lambda c, s: None)
        elif kind == "discrete" or (kind is None and stateful):
            self.DeclareDiscreteState(4)
        if kind == "discrete":
            self.DeclarePeriodicDiscreteUpdateEvent(period, offset, lambda c, s: None)
        elif kind == "publish":
            self.DeclarePeriodicPublishEvent(period, offset, lambda c: None)


def timed(diagram, duration: float) -> tuple[float, Simulator]:
    simulator = Simulator(diagram)
    simulator.Initialize()
    start = time.perf_counter()
    simulator.AdvanceTo(duration)
    return time.perf_counter() - start, simulator


def per_event() -> None:
    print("one system's periodic event (empty) among N systems with state, 2000 events: "
          "microseconds an event")
    sizes = (1, 5, 10, 20, 40)
    print(f"{'kind':>13s} " + " ".join(f"{f'N={n}':>7s}" for n in sizes))
    for kind in KINDS:
        row = []
        for n in sizes:
            builder = DiagramBuilder()
            builder.AddSystem(Empty(kind, 0.02))
            for _ in range(n - 1):
                builder.AddSystem(Empty(None))
            wall, _ = timed(builder.Build(), 40.0)
            row.append(wall / 2000 * 1e6)
        print(f"{kind:>13s} " + " ".join(f"{v:7.1f}" for v in row))


def arch_loop(empty: bool = False):
    """The fig13_arch closed loop built with its Python systems' periodic event
    declarations recorded: (the scenario, the loop, [(kind, period, offset)]). ``empty``:
    each of those events' callbacks replaced by one that does nothing (the diagram, its
    C++ systems — the plant, the noise sources, the loggers — and their events as they are)."""
    from mssr_drake.diagram import build_closed_loop
    from mssr_drake.experiments.navigation import NAVIGATION_LOGS, check_navigation_scenario
    from mssr_drake.scenario import load_scenario

    declared = []
    originals = {kind: getattr(LeafSystem, name) for kind, name in KINDS.items()}

    def nothing(*args):
        return None

    def recording(kind):
        def declare(self, *args, **kwargs):
            period = args[0] if args else kwargs["period_sec"]
            offset = args[1] if len(args) > 1 else kwargs["offset_sec"]
            declared.append((kind, float(period), float(offset)))
            if empty:
                if len(args) > 2:
                    args = (*args[:2], nothing, *args[3:])
                else:
                    kwargs = {k: (nothing if k in ("update", "publish") else v)
                              for k, v in kwargs.items()}
            return originals[kind](self, *args, **kwargs)
        return declare

    for kind, name in KINDS.items():
        setattr(LeafSystem, name, recording(kind))
    try:
        scenario = load_scenario(scenario_name="fig13_arch")
        check_navigation_scenario(scenario)
        loop = build_closed_loop(scenario, extra_logs=NAVIGATION_LOGS)
    finally:
        for kind, name in KINDS.items():
            setattr(LeafSystem, name, originals[kind])
    return scenario, loop, declared


def leaf_systems(system) -> int:
    if isinstance(system, Diagram):
        return sum(leaf_systems(s) for s in system.GetSystems())
    return 1


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    if args.rounds < 1:
        parser.error(f"--rounds must be at least 1, not {args.rounds}")
    per_event()
    from mssr_drake.diagram import make_simulator

    scenario, loop, declared = arch_loop()
    counts = {kind: sum(1 for k, _, _ in declared if k == kind) for kind in KINDS}
    print(f"\nfig13_arch: {leaf_systems(loop.diagram)} leaf systems; periodic events its "
          "Python systems declare: " + ", ".join(f"{v} {k}" for k, v in counts.items()))
    walls = {False: [], True: []}
    ran = scenario.simulation_duration
    for _ in range(args.rounds):
        for empty in (False, True):
            scenario, loop, _ = arch_loop(empty)
            simulator = make_simulator(scenario, loop)
            if empty:
                simulator.clear_monitor()    # (its planner plans nothing: not a failure)
            start = time.perf_counter()
            # (the run ends at the goal; the empty one, going nowhere, for as long)
            simulator.AdvanceTo(ran if empty else scenario.simulation_duration)
            walls[empty].append(time.perf_counter() - start)
            if not empty:
                ran = simulator.get_context().get_time()
            counts = (simulator.get_num_steps_taken(), simulator.get_num_unrestricted_updates(),
                      simulator.get_num_discrete_updates(), simulator.get_num_publishes())
            print(f"  {'empty callbacks' if empty else 'the arch run':>15s}: "
                  f"{simulator.get_context().get_time():.1f} s "
                  f"simulated in {walls[empty][-1]:.2f} s ({counts[0]} steps, {counts[1]} "
                  f"unrestricted updates, {counts[2]} discrete, {counts[3]} publishes)")
    print(f"best of {args.rounds}: the run {min(walls[False]):.2f} s, its diagram with every "
          f"Python event's callback empty {min(walls[True]):.2f} s: "
          f"{100 * min(walls[True]) / min(walls[False]):.0f}% of the run")

if __name__ == "__main__":
    main()
