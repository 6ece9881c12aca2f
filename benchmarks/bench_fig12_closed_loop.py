"""Benchmark: the fig. 12 closed loop in the Drake diagram against a plain numpy loop.

Both run the same math: the controller's ``pose_control_step`` at its 50 Hz
update and the plant's ``differential_drive_derivatives`` under fixed-step
RK3 (Kutta's, the default SimulatorConfig's), for the same simulated time.
Prints simulated seconds per wall second of each and their ratio, measured
in one run. These machines are noisy: the variants are run interleaved,
``--repeats`` rounds of each, and the ratio is given as the median of the
per-round ratios with its range.

    python benchmarks/bench_fig12_closed_loop.py [--duration 60] [--repeats 7]

Goal (issue 2): the Drake diagram within 1.5x of the plain loop.
"""

import argparse
import time

import numpy as np

from mssr_drake.analysis.batch import rk3_step
from mssr_drake.diagram import build_closed_loop, make_simulator
from mssr_drake.experiments.pose_control import simulate_pose_control
from mssr_drake.kinematics import differential_drive_derivatives
from mssr_drake.scenario import load_scenario
from mssr_drake.systems.navigation.lyapunov_math import pose_control_step


def plain_loop(scenario, duration):
    controller, robot = scenario.controller, scenario.robot
    pose = np.array(scenario.initial_pose.to_vector())
    goal = np.array(scenario.goal_pose.to_vector())
    at_goal = aligning = 0.0
    h = controller.update_period
    poses = []
    for _ in range(int(round(duration / h))):
        step = pose_control_step(pose, goal, at_goal, controller, robot, aligning)
        at_goal, aligning = step["at_goal"], step["aligning"]
        w_R, w_L = step["omega_R"], step["omega_L"]
        pose = rk3_step(lambda x: differential_drive_derivatives(x, w_R, w_L, robot)[0], pose, h)
        poses.append(pose)
    return np.array(poses)


def drake_bare(scenario, duration):
    loop = build_closed_loop(scenario)
    simulator = make_simulator(scenario, loop)
    simulator.AdvanceTo(duration)
    return simulator


def timed(fn):
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=60.0, help="simulated seconds per run")
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    scenario = load_scenario(scenario_name="fig12_90")
    scenario.stop_at_goal = False  # both run the whole duration
    scenario.simulation_duration = args.duration

    # The same trajectory, first (sanity: it is the same math).
    plain = plain_loop(scenario, args.duration)
    log = simulate_pose_control(scenario)
    assert np.allclose(plain[-1], log.pose()[-1], atol=1e-9), (plain[-1], log.pose()[-1])

    variants = {
        "plain numpy loop": lambda: plain_loop(scenario, args.duration),
        "Drake diagram (no logging)": lambda: drake_bare(scenario, args.duration),
        "Drake diagram + 5 loggers, as mssr runs it": lambda: simulate_pose_control(scenario),
    }
    times = {name: [] for name in variants}
    for _ in range(args.repeats):  # interleaved, so that drifts hit every variant alike
        for name, fn in variants.items():
            times[name].append(timed(fn))
    times = {name: np.array(t) for name, t in times.items()}
    plain = times["plain numpy loop"]
    print(f"fig. 12 closed loop, {args.duration:g} s simulated, controller at "
          f"{1 / scenario.controller.update_period:g} Hz, {args.repeats} interleaved rounds")
    print(f"{'':44s} {'sim s / wall s':>15s} {'median wall s':>14s} "
          f"{'time / plain (median, range)':>30s}")
    for name, t in times.items():
        ratio = t / plain
        print(f"{name:44s} {args.duration / np.median(t):15.1f} {np.median(t):14.4f} "
              f"{np.median(ratio):12.2f}x  [{ratio.min():.2f}, {ratio.max():.2f}]")
    ratio = times["Drake diagram (no logging)"] / plain
    print(f"ratio (Drake diagram time / plain loop time): median {np.median(ratio):.2f}, "
          f"range [{ratio.min():.2f}, {ratio.max():.2f}] "
          f"(goal <= 1.5: {'met' if np.median(ratio) <= 1.5 else 'NOT met'})")


if __name__ == "__main__":
    main()
