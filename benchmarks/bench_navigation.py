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
    check_navigation_scenario(scenario)
    loop = build_closed_loop(scenario, extra_logs=NAVIGATION_LOGS)
    simulator = make_simulator(scenario, loop)
    start = time.perf_counter()
    simulator.AdvanceTo(scenario.simulation_duration)
    wall = time.perf_counter() - start
    return simulator.get_context().get_time(), wall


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
    args = parser.parse_args()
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


if __name__ == "__main__":
    main()
