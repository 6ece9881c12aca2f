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
"""

import argparse
import os
import tempfile
import time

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
    from mssr_drake.diagram import build_closed_loop, make_simulator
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
    try:
        import irsim as ir
    except ImportError:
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


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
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
        print("IR-SIM not installed (pip install -r benchmarks/requirements.txt)")


if __name__ == "__main__":
    main()
