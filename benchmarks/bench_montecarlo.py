"""Benchmark: Monte Carlo samples per second with 1 and 2 worker processes.

The ``ekf`` study (fig. 11's route, shortened by ``--duration``), two ways:

- warm pools: the pool warmed first (every worker has imported pydrake and run one
  sample), then ``--runs`` samples timed;
- end to end: the command a user runs, ``mssr montecarlo ekf --workers W`` in a fresh
  process, its own ``wall_time_s`` (summary.json: the study's set-up, the pool's start-up
  and every sample), 1 and 2 workers interleaved ``--rounds`` times, the best of each.

Parallel efficiency = (rate with 2) / (2 × rate with 1); the samples must be the same.

    python benchmarks/bench_montecarlo.py [--runs 8] [--duration 10] [--rounds 2]

Goals: (issue 4) at least 85% on warm pools on two cores; (issue 26) at least 90% end to
end, the workers forked from a fork server that imported pydrake once.
"""

import argparse
import csv
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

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


def end_to_end(workers, runs, duration, out: Path) -> tuple[float, list]:
    """(the command's wall_time_s, its samples as (seed, metrics)) of ``mssr montecarlo ekf``
    with ``workers`` in a fresh process."""
    subprocess.run([sys.executable, "-m", "mssr_drake.cli", "montecarlo", "ekf", "--runs",
                    str(runs), "--seed", "0", "--workers", str(workers), "--quiet", "--set",
                    f"simulation_duration: {duration}", "--out", str(out), "--overwrite"],
                   check=True, stdout=subprocess.DEVNULL)
    wall = json.loads((out / "summary.json").read_text())["wall_time_s"]
    with open(out / "samples.csv") as f:
        rows = [{k: v for k, v in row.items() if k != "wall_s"} for row in csv.DictReader(f)]
    return wall, rows


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=8)
    parser.add_argument("--duration", type=float, default=10.0, help="simulated seconds per sample")
    parser.add_argument("--rounds", type=int, default=2, help="end-to-end rounds")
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
    walls = {1: [], 2: []}
    samples = {}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.rounds):
            for workers in (1, 2):
                wall, rows = end_to_end(workers, args.runs, args.duration,
                                        Path(tmp) / f"w{workers}")
                walls[workers].append(wall)
                samples[workers] = rows
    t1, t2 = min(walls[1]), min(walls[2])
    efficiency = t1 / (2 * t2)
    print(f"end to end (mssr montecarlo ekf, its wall_time_s, best of {args.rounds}): "
          f"1 worker {t1:.1f} s, 2 workers {t2:.1f} s")
    print(f"parallel efficiency: {100 * efficiency:.0f}%  (goal >= 90%: "
          f"{'met' if efficiency >= 0.90 else 'NOT met'}); identical results: "
          f"{samples[1] == samples[2]}")


if __name__ == "__main__":
    main()
