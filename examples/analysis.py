"""A closed-loop analysis from Python: Drake's Linearize of the pose controller and the
robot's kinematics at the goal, and a small Monte Carlo study through the engine's API.

    python examples/analysis.py [--runs N] [--workers K]

1. The closed loop in the paper's navigation variables (ρ, α, φ) — the kinematics of
   eq. 19 driven by the Lyapunov law of eq. 20, one continuous-time Drake system whose
   derivatives call the controller's and the model's own functions — is linearised by
   ``pydrake.systems.primitives.Linearize`` at the goal; its eigenvalues are compared
   with the characteristic polynomial (s + k_v)(s² + k_α s + h k_v²).
2. A study of our own: each sample starts the robot at a random pose 1–3 m from the
   goal, runs the full diagram and reports the final error and the time to the goal;
   ``run_study`` spreads the samples over worker processes (or a Dask cluster's
   executor), ``write_study`` writes samples.csv, summary.json and the figures.

Exit status 0 when the linearisation is stable and every sample reaches the goal.
"""

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from pydrake.systems.primitives import Linearize

import mssr_drake as mssr


def linearize_at_goal(gains) -> np.ndarray:
    """The eigenvalues of Drake's linearisation of the closed loop at the goal."""
    system = mssr.NavigationClosedLoop(gains=gains)
    context = system.CreateDefaultContext()
    context.SetContinuousState([mssr.LINEARIZATION_RHO, 0.0, 0.0])   # ρ → 0: eq. 19 divides by ρ
    linear = Linearize(system, context, equilibrium_check_tolerance=1e-6)
    return np.linalg.eigvals(linear.A())


def random_start(scenario, seed: int) -> dict:
    """One sample (a module-level function: it travels to the workers by name)."""
    rng = np.random.default_rng(seed)
    distance, bearing = rng.uniform(1.0, 3.0), rng.uniform(-math.pi, math.pi)
    goal = scenario.goal_pose
    start = [goal.x + distance * math.cos(bearing), goal.y + distance * math.sin(bearing),
             math.degrees(rng.uniform(-math.pi, math.pi))]
    scenario.initial_pose.x, scenario.initial_pose.y, scenario.initial_pose.theta_deg = start
    log = mssr.simulate_pose_control(scenario)
    error = math.hypot(log["x"][-1] - goal.x, log["y"][-1] - goal.y)
    reached = bool(log["at_goal"][-1] > 0.5)
    return {"lyapunov": {"start_distance_m": distance, "final_position_error_m": error,
                         "time_s": float(log.t[-1]), "reached_goal": reached}}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=6)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=None, help="default: a temporary folder")
    args = parser.parse_args()

    scenario = mssr.load_scenario(scenario_name="default")
    g = scenario.controller
    eigenvalues = linearize_at_goal(g)
    expected = np.concatenate([[-g.k_v], np.roots([1.0, g.k_alpha, g.h * g.k_v**2])])
    print("Linearize at the goal, eigenvalues:", np.round(np.sort_complex(eigenvalues), 6))
    print("(s + k_v)(s² + k_α s + h k_v²) roots: ", np.round(np.sort_complex(expected), 6))
    stable = bool(np.max(eigenvalues.real) < 0)

    out = args.out or Path(tempfile.mkdtemp(prefix="mssr-analysis-"))
    start = time.perf_counter()
    with mssr.local_executor(args.workers) as executor, mssr.show_progress():
        records = mssr.run_study(random_start, scenario, runs=args.runs, seed=1,
                                 executor=executor, label="random starts")
    summary = mssr.write_study(out, "random_starts", records, runs=args.runs, seed=1,
                               backend="local processes", workers=args.workers,
                               wall_s=time.perf_counter() - start)
    stats = summary["configs"]["lyapunov"]
    print(f"{summary['succeeded']} of {args.runs} samples ran; reached the goal: "
          f"{stats['reached_goal']['mean']:.0%}; final error "
          f"{1000 * stats['final_position_error_m']['mean']:.2f} mm (mean); time to goal "
          f"{stats['time_s']['mean']:.1f} s (mean); files in {out}")
    reached_all = summary["succeeded"] == args.runs and stats["reached_goal"]["mean"] == 1.0
    return 0 if stable and reached_all else 1


if __name__ == "__main__":
    sys.exit(main())
