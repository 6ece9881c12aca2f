"""Benchmark: Monte Carlo samples per second with 1 and 2 worker processes.

The ``ekf`` study (fig. 11's route, shortened by ``--duration``), the pool
warmed first (every worker has imported pydrake and run one sample), then
``--runs`` samples timed. Parallel efficiency = (rate with 2) / (2 × rate with 1).

    python benchmarks/bench_montecarlo.py [--runs 8] [--duration 10]

Goal (issue 4): at least 85% parallel efficiency on two cores.
"""

import argparse
import time

from mssr_drake.analysis.montecarlo import local_executor, run_study
from mssr_drake.experiments.studies import STUDIES
from mssr_drake.scenario import load_scenario

EKF = STUDIES["ekf"].sample


def rate(workers, scenario, runs):
    with local_executor(workers) as executor:
        run_study(EKF, scenario, runs=workers, seed=999, executor=executor, progress=False)
        start = time.perf_counter()
        records = run_study(EKF, scenario, runs=runs, seed=0, executor=executor, progress=False)
        wall = time.perf_counter() - start
    assert all(r["error"] is None for r in records), [r["error"] for r in records]
    return runs / wall, wall, records


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=8)
    parser.add_argument("--duration", type=float, default=10.0, help="simulated seconds per sample")
    args = parser.parse_args()
    scenario = load_scenario(scenario_name="montecarlo_ekf",
                             scenario_text=f"simulation_duration: {args.duration}")
    r1, w1, rec1 = rate(1, scenario, args.runs)
    r2, w2, rec2 = rate(2, scenario, args.runs)
    same = [(r["seed"], r["metrics"]) for r in rec1] == [(r["seed"], r["metrics"]) for r in rec2]
    print(f"ekf study, {args.runs} samples of {args.duration:g} s simulated, warm pools")
    print(f"1 worker : {r1:.3f} samples/s ({w1:.1f} s)")
    print(f"2 workers: {r2:.3f} samples/s ({w2:.1f} s)")
    efficiency = r2 / (2 * r1)
    print(f"parallel efficiency: {100 * efficiency:.0f}%  (goal >= 85%: "
          f"{'met' if efficiency >= 0.85 else 'NOT met'}); identical results: {same}")


if __name__ == "__main__":
    main()
