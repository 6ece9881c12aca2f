"""The whole fig. 13 closed loop in simulated seconds per wall second, beside IR-SIM.

Ours: the `fig13_arch` scenario (the 3D sweep, the projection, the EKF, the
planner, the potential field, the controller, the safety arbiter, the sonar
ring and the loggers) on one core, `Simulator.AdvanceTo` timed alone (the
collision check after the run is not). IR-SIM (`ir-sim` on PyPI, a benchmark-only
dependency): a differential-drive robot of the same footprint with a 2D lidar
(181 beams over 180°, 8 m) driving toward the same goal through an equivalent 2D
world (the corridor's walls and the gate's posts), headless, stepped at our
controller's 50 Hz for the same simulated time. IR-SIM simulates a 2D world with
a single lidar and a straight-to-goal behaviour; ours a 3D world with six sensors
and the whole navigation stack, so the ratio says what the whole stack costs.

    python benchmarks/bench_navigation.py [--repeat 3]
    python benchmarks/bench_navigation.py --against OTHER_CHECKOUT [--rounds 8] [--repeat 3]
    python benchmarks/bench_navigation.py --people 8      # the building with 8 people / without
                                                          # (--repeat rounds, interleaved;
                                                          # --map: localized on its map)

``--against`` is an A/B in one run: ours from this checkout and from another one (an
older commit's worktree, say) in alternating fresh processes, one core each, the best
of ``--repeat`` runs in each; it prints the median of the per-round ratios (this /
other) and the ratio of the two best runs: 1 is no slower.
"""

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from peers import import_peer

os.environ.setdefault("OMP_NUM_THREADS", "1")      # one core
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
# headless, as ours draws (else IR-SIM's pyplot tries Tk and Qt first, and says so)
os.environ.setdefault("MPLBACKEND", "Agg")

IRSIM_WORLD = """
world:
  height: 11
  width: 6
  step_time: {step}
  sample_time: {step}
  offset: [-3, -2]
  collision_mode: 'stop'
  control_mode: 'auto'

robot:
  - kinematics: {{name: 'diff'}}
    shape: {{name: 'circle', radius: 0.32}}
    state: [0, 0, 1.5708]
    goal: [0, 7, 0]
    vel_max: [0.5, 1.5]
    behavior: {{name: 'dash'}}
    sensors:
      - name: 'lidar2d'
        range_min: 0
        range_max: 8
        angle_range: 3.1416
        number: 181
        noise: True
        std: 0.005
        offset: [0.0, 0, 0]

obstacle:
  - shape: {{name: 'rectangle', length: 5.2, width: 0.1}}
    state: [0, -1.55, 0]
  - shape: {{name: 'rectangle', length: 5.2, width: 0.1}}
    state: [0, 8.55, 0]
  - shape: {{name: 'rectangle', length: 10, width: 0.1}}
    state: [-2.55, 3.5, 1.5708]
  - shape: {{name: 'rectangle', length: 10, width: 0.1}}
    state: [2.55, 3.5, 1.5708]
  - shape: {{name: 'rectangle', length: 0.1, width: 0.1}}
    state: [-0.9, 3.5, 0]
  - shape: {{name: 'rectangle', length: 0.1, width: 0.1}}
    state: [0.9, 3.5, 0]
"""


def ours() -> tuple[float, float]:
    """(simulated seconds, wall seconds of AdvanceTo) of the fig13_arch closed loop."""
    import mssr_drake

    if (Path(mssr_drake.__file__).parent / "diagram.py").exists():
        from mssr_drake.diagram import build_closed_loop, make_simulator
    else:                        # a checkout from before the renovation (for --against)
        from mssr_drake.simulation import build_closed_loop, make_simulator
    from mssr_drake.experiments.navigation import NAVIGATION_LOGS, check_navigation_scenario
    from mssr_drake.scenario import load_scenario

    scenario = load_scenario(scenario_name="fig13_arch")
    _, simulator, wall, _ = _timed_run(scenario, build_closed_loop, make_simulator,
                                    check_navigation_scenario, NAVIGATION_LOGS)
    return simulator.get_context().get_time(), wall


def _timed_run(scenario, build_closed_loop, make_simulator, check, logs):
    """The closed loop of ``scenario`` built and run, ``AdvanceTo`` timed alone: (loop,
    simulator, wall seconds, the process's CPU seconds). (The functions passed in: an older
    checkout has them in other modules.)"""
    check(scenario)
    loop = build_closed_loop(scenario, extra_logs=logs)
    simulator = make_simulator(scenario, loop)
    start, cpu = time.perf_counter(), time.process_time()
    simulator.AdvanceTo(scenario.simulation_duration)
    return loop, simulator, time.perf_counter() - start, time.process_time() - cpu


def irsim(sim_time: float, step: float = 0.02) -> tuple[float, float] | None:
    ir, _ = import_peer("irsim", "ir-sim")
    if ir is None:
        return None
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, "arch_corridor_2d.yaml")
        with open(path, "w") as f:
            f.write(IRSIM_WORLD.format(step=step))
        env = ir.make(path, display=False, disable_all_plot=True, log_level="ERROR")
        steps = int(round(sim_time / step))
        start = time.perf_counter()
        for _ in range(steps):
            env.step()
        wall = time.perf_counter() - start
        env.end(0)
    return steps * step, wall


#: The building run: ``sample_floor_plan``'s 30 m × 50 m plan at 5 cm (the one of
#: docs/commands/world.md), from a room on the west side to one on the east (issue 14).
BUILDING_START, BUILDING_GOAL = (-10.5, -3.5, 0.0), (9.5, 19.5, 0.0)
BUILDING_ORIGIN = (-15.5, -25.5)
BUILDING_RESOLUTION = 0.05
#: IR-SIM's share of the building run [simulated s]: its cost per step does not change along
#: the way (a straight dash at the goal, stopped by the first wall, its lidar cast every
#: step against the grid), so a part of the route gives its rate.
BUILDING_IRSIM_S = 20.0


def building(folder: Path, people: int = 0, irsim_too: bool = True,
             known_map: bool = False) -> dict:
    """Issue 14: ``mssr navigate`` across the building (the map made a world by
    ``from-map``; the map the scenario's covering it), ``AdvanceTo`` timed alone, against
    IR-SIM on the same map image (its ``obstacle_map``: a grid map) and the same start and
    goal, the robot and lidar as for the arch corridor, one core. ``people``: that many
    walking in it (``--people``, as :func:`~mssr_drake.experiments.navigation.with_people`
    sets them). ``known_map``: the robot localized on the building's map (``--map``), as a
    user in their own building runs it, rather than drawing its own as it goes."""
    import resource

    from PIL import Image

    from mssr_drake.diagram import build_closed_loop, make_simulator
    from mssr_drake.experiments.navigation import (
        NAVIGATION_LOGS,
        check_navigation_scenario,
        navigation_scenario,
        with_people,
    )
    from mssr_drake.map_world import sample_floor_plan, world_from_map
    from mssr_drake.maps import save_image_map
    from mssr_drake.messages import REACHED

    image = sample_floor_plan(30.0, 50.0, BUILDING_RESOLUTION)
    save_image_map(image, folder / "plan", BUILDING_RESOLUTION, (*BUILDING_ORIGIN, 0.0))
    made = world_from_map(folder / "plan.yaml", folder / "world")
    # (as `mssr navigate --world … --start … --goal … [--map plan.yaml]` makes it)
    scenario = navigation_scenario(world=folder / "world" / "world.sdf", start=BUILDING_START,
                                   goal=BUILDING_GOAL,
                                   map=folder / "plan.yaml" if known_map else None,
                                   scenario_name="navigate",
                                   overrides=["navigation: {narrow_passages: true}"])
    with_people(scenario, people or None)
    loop, simulator, wall, cpu = _timed_run(scenario, build_closed_loop, make_simulator,
                                       check_navigation_scenario, NAVIGATION_LOGS)
    sim_s = simulator.get_context().get_time()
    ours_rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    status = loop.navigation.GetOutputPort("planner_status").Eval(
        loop.navigation.GetMyContextFromRoot(simulator.get_context()))
    row = {"boxes": made["boxes"], "cells": image.size, "sim_s": sim_s, "wall_s": wall,
           "cpu_s": cpu,
           "reached": int(status[0]) == REACHED, "rss_mb": ours_rss, "irsim": None}
    ir, _ = import_peer("irsim", "ir-sim") if irsim_too else (None, None)
    if ir is not None:
        Image.fromarray(image).save(folder / "plan.png")
        rows, cols = image.shape
        robot = IRSIM_WORLD.format(step=0.02).split("robot:")[1].split("obstacle:")[0]
        robot = robot.replace("state: [0, 0, 1.5708]", f"state: {list(BUILDING_START)}")
        robot = robot.replace("goal: [0, 7, 0]", f"goal: {list(BUILDING_GOAL)}")
        path = folder / "building_2d.yaml"
        path.write_text(f"world:\n  height: {rows * BUILDING_RESOLUTION}\n"
                        f"  width: {cols * BUILDING_RESOLUTION}\n  step_time: 0.02\n"
                        f"  sample_time: 0.02\n  offset: {list(BUILDING_ORIGIN)}\n"
                        f"  collision_mode: 'stop'\n  control_mode: 'auto'\n"
                        f"  obstacle_map: '{folder / 'plan.png'}'\n  mdownsample: 1\n"
                        f"\nrobot:{robot}" + irsim_walkers(people, image.shape))
        env = ir.make(str(path), display=False, disable_all_plot=True, log_level="ERROR")
        steps = int(round(BUILDING_IRSIM_S / 0.02))
        start = time.perf_counter()
        for _ in range(steps):
            env.step()
        row["irsim"] = (steps * 0.02, time.perf_counter() - start)
        env.end(0)
    return row


def irsim_walkers(count: int, shape) -> str:
    """IR-SIM's moving obstacles for ``count`` people: circles of a person's radius that
    wander between random points of the map's bounds at up to 1 m/s, each avoiding the
    others by RVO (its reciprocal velocity obstacles; IR-SIM has no social force) — its own
    kind of walker, for its speed beside ours."""
    if not count:
        return ""
    rows, cols = shape
    lo = [BUILDING_ORIGIN[0] + 0.5, BUILDING_ORIGIN[1] + 0.5, -3.14]
    hi = [BUILDING_ORIGIN[0] + cols * BUILDING_RESOLUTION - 0.5,
          BUILDING_ORIGIN[1] + rows * BUILDING_RESOLUTION - 0.5, 3.14]
    return (f"\nobstacle:\n  - number: {count}\n"
            f"    distribution: {{name: 'random', range_low: {lo}, range_high: {hi}}}\n"
            f"    kinematics: {{name: 'omni'}}\n    shape: {{name: 'circle', radius: 0.25}}\n"
            f"    vel_min: [-1.0, -1.0]\n    vel_max: [1.0, 1.0]\n"
            f"    behavior: {{name: 'rvo', wander: True, range_low: {lo}, range_high: {hi}, "
            f"vxmax: 1.0, vymax: 1.0, factor: 1.0}}\n")


def _child(tree: Path, repeat: int) -> tuple[float, float]:
    """The best of ``repeat`` runs of ``ours()`` in one fresh process with ``tree``'s package
    first on the path: (simulated seconds, wall seconds)."""
    env = dict(os.environ, PYTHONPATH=str(tree), OMP_NUM_THREADS="1",
               OPENBLAS_NUM_THREADS="1")
    out = subprocess.run([sys.executable, __file__, "--child", "--repeat", str(repeat)],
                         env=env, check=True, capture_output=True, text=True,
                         cwd=tempfile.gettempdir()).stdout
    sim_s, wall_s = map(float, out.split()[-2:])
    return sim_s, wall_s


def against(other: Path, rounds: int, repeat: int) -> None:
    here = Path(__file__).resolve().parent.parent
    rows = []
    for k in range(rounds):          # alternate which goes first: drift hits both alike
        order = [("this", here), ("other", other)]
        runs = {name: _child(tree, repeat)
                for name, tree in (order if k % 2 == 0 else order[::-1])}
        rows.append(runs)
        (s_a, w_a), (s_b, w_b) = runs["this"], runs["other"]
        print(f"round {k + 1}: this {s_a / w_a:6.1f} sim-s/wall-s ({s_a:.2f} s in {w_a:.3f} s), "
              f"other {s_b / w_b:6.1f} ({s_b:.2f} s in {w_b:.3f} s): "
              f"ratio {(s_a / w_a) / (s_b / w_b):.3f}", flush=True)
    ratios = [(r["this"][0] / r["this"][1]) / (r["other"][0] / r["other"][1]) for r in rows]
    best = {name: min(r[name][1] for r in rows) for name in ("this", "other")}
    print(f"fig13_arch closed loop, {rounds} interleaved rounds of best-of-{repeat} runs: "
          f"this {here}, other {other}")
    print(f"ratio this/other (1 = as fast; > 1 faster): median {statistics.median(ratios):.3f}, "
          f"range {min(ratios):.3f}–{max(ratios):.3f}; of the best runs "
          f"{best['other'] / best['this']:.3f} ({best['this']:.3f} s against "
          f"{best['other']:.3f} s)")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--against", type=Path, default=None, metavar="CHECKOUT",
                        help="A/B against another checkout of the project")
    parser.add_argument("--rounds", type=int, default=8, help="A/B rounds (with --against)")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--building-only", action="store_true",
                        help="only the building run (issue 14)")
    parser.add_argument("--map", action="store_true",
                        help="with --people: both runs localized on the building's map")
    parser.add_argument("--people", type=int, default=0, metavar="N",
                        help="the building run with N people walking in it against the same "
                             "run without them (issue 22)")
    args = parser.parse_args()
    if args.people:
        print_people(args.people, args.repeat, known_map=args.map)
        return
    if args.building_only:
        print_building()
        return
    if args.child:
        print(*min((ours() for _ in range(args.repeat)), key=lambda r: r[1]))
        return
    if args.against is not None:
        against(args.against.resolve(), args.rounds, args.repeat)
        return
    rows = []
    for _ in range(args.repeat):
        sim_s, wall_s = ours()
        peer = irsim(sim_s)
        rows.append((sim_s, wall_s, peer))
    print(f"fig13_arch closed loop, {args.repeat} runs, one core")
    for sim_s, wall_s, peer in rows:
        line = (f"ours  {sim_s:6.1f} s simulated in {wall_s:6.2f} s: "
                f"{sim_s / wall_s:6.1f} sim-s/wall-s")
        if peer is not None:
            line += (f"   IR-SIM {peer[0]:6.1f} s in {peer[1]:6.2f} s: "
                     f"{peer[0] / peer[1]:6.1f} sim-s/wall-s   ratio ours/IR-SIM "
                     f"{(sim_s / wall_s) / (peer[0] / peer[1]):.2f}")
        print(line)
    best = max(s / w for s, w, _ in rows)
    print(f"best: {best:.1f} simulated seconds per wall second (goal >= 20: "
          f"{'met' if best >= 20 else 'NOT met'})")
    if rows[0][2] is None:
        print(f"IR-SIM left out: {import_peer('irsim', 'ir-sim')[1]}")
    print_building()


def print_building():
    with tempfile.TemporaryDirectory() as folder:
        row = building(Path(folder))
    rate = row["sim_s"] / row["wall_s"]
    print(f"\nbuilding: {row['boxes']} boxes from a 30 m x 50 m map at 5 cm "
          f"({row['cells']} cells), {BUILDING_START[:2]} to {BUILDING_GOAL[:2]}: ours "
          f"{'reached the goal' if row['reached'] else 'did NOT reach the goal'} in "
          f"{row['sim_s']:.1f} s simulated, {row['wall_s']:.1f} s wall: {rate:.2f} sim-s/wall-s, "
          f"peak memory {row['rss_mb']:.0f} MB")
    if row["irsim"] is not None:
        peer = row["irsim"][0] / row["irsim"][1]
        print(f"IR-SIM on the same map image: {row['irsim'][0]:.0f} s in {row['irsim'][1]:.1f} s: "
              f"{peer:.2f} sim-s/wall-s; ratio ours/IR-SIM {rate / peer:.2f} (goal >= 1.0: "
              f"{'met' if rate >= peer else 'NOT met'})")


def print_people(count: int, rounds: int = 3, known_map: bool = False) -> None:
    """The building run with ``count`` people against the same run without, one core, in
    ``rounds`` interleaved rounds (the order alternating; IR-SIM in the first): the ratio of
    their simulated seconds per wall second, the median of the rounds' (issue 22's floor:
    within 20 %) and that of the best runs. (The run without people takes a few seconds:
    one round's ratio moved 0.75–0.94 with the machine's load.) ``known_map``: both runs
    localized on the building's map (``--map``)."""
    rows = {0: [], count: []}
    for k in range(max(1, rounds)):
        for n in ((0, count) if k % 2 == 0 else (count, 0)):
            with tempfile.TemporaryDirectory() as folder:
                rows[n].append(building(Path(folder), people=n, irsim_too=k == 0,
                                        known_map=known_map))
        rate = {n: r[-1]["sim_s"] / r[-1]["wall_s"] for n, r in rows.items()}
        print(f"round {k + 1}: " + ", ".join(
            f"{n} people {rate[n]:.2f} sim-s/wall-s ({r[-1]['sim_s']:.1f} s in "
            f"{r[-1]['wall_s']:.1f} s, CPU {r[-1]['cpu_s']:.1f} s, "
            f"{'reached' if r[-1]['reached'] else 'NOT reached'})"
            for n, r in rows.items()) + f": ratio {rate[count] / rate[0]:.3f}", flush=True)
    ratios = [(b["sim_s"] / b["wall_s"]) / (a["sim_s"] / a["wall_s"])
              for a, b in zip(rows[0], rows[count])]
    best = {n: max(r["sim_s"] / r["wall_s"] for r in runs) for n, runs in rows.items()}
    peer = {n: runs[0]["irsim"][0] / runs[0]["irsim"][1] for n, runs in rows.items()
            if runs[0]["irsim"]}
    for n in rows:
        line = f"building, {n} people: best {best[n]:.2f} sim-s/wall-s"
        if n in peer:
            line += (f"; IR-SIM with {n} moving obstacles (RVO): {peer[n]:.2f} sim-s/wall-s, "
                     f"ours/IR-SIM {best[n] / peer[n]:.2f}")
        print(line)
    ratio = statistics.median(ratios)
    # (the same in CPU seconds, which another process's load moves less than the wall's)
    cpu = statistics.median((b["sim_s"] / b["cpu_s"]) / (a["sim_s"] / a["cpu_s"])
                            for a, b in zip(rows[0], rows[count]))
    print(f"{'on the known map, ' if known_map else ''}"
          f"with {count} people / without, {rounds} rounds: median {ratio:.2f} (range "
          f"{min(ratios):.2f}–{max(ratios):.2f}; of the best runs {best[count] / best[0]:.2f}; "
          f"in CPU seconds {cpu:.2f}) (floor >= 0.8: {'met' if ratio >= 0.8 else 'NOT met'})"
          + (f"; IR-SIM's own: {peer[count] / peer[0]:.2f}" if len(peer) == 2 else ""))


if __name__ == "__main__":
    main()
