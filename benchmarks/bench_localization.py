"""Localization on a known map: one tracking update, a global update, the building run, and
the estimate at rest.

- **tracking**: the localizer's work on one LMS frame (its points in the band with the motion
  between the beams taken out, the correlative window, the refinement, the covariance), on the
  frames of a real run across the 30 m × 50 m floor plan (recorded first), one core: the median
  and p95 [ms]. The issue's floor: ≤ 5 ms median.
- **global**: one particle-filter update (the motion model, the likelihood field's weights of
  60 points, KLD resampling) at 10⁴ and 10⁵ particles, and one global branch-and-bound search of
  the whole map on a turn's worth of frames [ms]. Beside them, AMCL's and Beluga's published
  figures (Ekumen's Beluga benchmark report, 2023-09-02: about 8 ms an update at 10⁴ particles
  and 80 ms at 10⁵, one thread, TurtleBot3 world) — quoted, not measured here.
- **building run**: the same route across the floor plan with and without ``--map`` (2 % wheel
  errors both), simulated seconds per wall second (``AdvanceTo`` timed alone), the best of
  ``--repeat`` each, alternated; and the ratio.
- **at rest**: the robot standing for 60 s on the map: how far its estimate moves, and its error
  against the truth.

    python benchmarks/bench_localization.py [--repeat 2] [--frames 120]
    python benchmarks/bench_localization.py --against OTHER_CHECKOUT [--rounds 3] [--repeat 1]

``--against``: the building run as it was (another checkout — an older commit's worktree —
without the map, as it could only run) against this one with the map, in alternating fresh
processes, one core each; the median of the per-round ratios (this / other: above 0.9 is
within 10 %).
"""

import argparse
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")      # one core
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

START, GOAL = (-10.5, -3.5, 0.0), (9.5, 19.5, 0.0)
WHEELS = "{sensors: {encoders: {right_wheel_radius_error: 0.02, left_wheel_radius_error: 0.02}}}"


def make_building(folder: Path) -> tuple[Path, Path]:
    """The 30 m × 50 m floor plan as a map_server map and the world made from it."""
    from mssr_drake.map_world import sample_floor_plan, world_from_map
    from mssr_drake.maps import save_image_map

    _, yaml_path = save_image_map(sample_floor_plan(30, 50, 0.05), folder / "plan", 0.05,
                                  (-15.5, -25.5, 0.0))
    world_from_map(yaml_path, folder / "world")
    return folder / "world" / "world.sdf", yaml_path


def scenario(world, known_map, *, goal=GOAL):
    from mssr_drake.experiments.navigation import navigation_scenario

    return navigation_scenario(world=world, map=known_map, start=START, goal=goal,
                               scenario_name="navigate", overrides=[WHEELS])


def record_frames(world, known_map, count: int):
    """(localizer, [(scan, EKF state), ...]) of the first frames the localizer takes in on the
    way across the building."""
    from mssr_drake.diagram import build_closed_loop, make_simulator
    from mssr_drake.lms import frame_period

    s = scenario(world, known_map)
    loop = build_closed_loop(s)
    simulator = make_simulator(s, loop)
    nav = loop.navigation
    localizer = nav.GetSubsystemByName("localizer")
    period = frame_period(s.scanner)
    frames, t, last = [], s.scanner.sweep_start_time + 0.5 * period + 1e-6, -1
    while len(frames) < count and t < 120.0:
        simulator.AdvanceTo(t)
        context = localizer.GetMyContextFromRoot(simulator.get_context())
        scan = localizer.GetInputPort("scan").Eval(context)
        if scan.frame > last and t > 14.0:           # on the way, after the start's sweep
            frames.append((scan, localizer.GetInputPort("ekf_state").Eval(context)))
            last = scan.frame
        t += period
    return localizer, frames


def time_tracking(localizer, frames):
    from mssr_drake.systems.navigation import localization_math as lm

    p = localizer.params
    times = []
    for scan, ekf in frames:
        start = time.perf_counter()
        points, directions, x_then, P_then = localizer._frame(scan, ekf)
        if len(points) >= p.min_points:
            keep = lm.thin_points(len(points), p.max_points)
            localizer.match_near(points[keep], directions[keep], x_then[:3], P_then[:3, :3])
            times.append(time.perf_counter() - start)
    return np.array(times)


def time_global(localizer, frames):
    from mssr_drake.systems.navigation import localization_math as lm
    from mssr_drake.systems.navigation import particle_filter_math as pf

    p, field = localizer.params, localizer.field
    rng = np.random.default_rng(0)
    scan, ekf = frames[len(frames) // 2]
    points, directions, _, _ = localizer._frame(scan, ekf)
    keep = lm.thin_points(len(points), p.particle_points)
    out = {}
    for n in (10_000, 100_000):
        particles = pf.sample_free_poses(field.free, field.origin, field.resolution, n, rng)
        weights = np.full(n, 1.0 / n)
        best = math.inf
        for _ in range(5):
            start = time.perf_counter()
            moved = pf.motion_update(particles, (0.05, 0.0, 0.01), p.odometry_alphas, rng)
            log_l = pf.log_weights(moved, points[keep], localizer.pf_table, field.origin,
                                   field.resolution, localizer.pf_low,
                                   rays=lm.unit_rays(directions[keep]),
                                   back_face=lm.BACK_FACE, packed=localizer.pf_packed)
            w = pf.normalized(np.log(weights) + log_l / p.scan_correlation)
            pf.kld_resample(moved, w, rng, min_particles=p.min_particles, max_particles=n,
                            epsilon=p.kld_epsilon, z=p.kld_z)
            best = min(best, time.perf_counter() - start)
        out[n] = best
    # The search's memory, as the localizer keeps it: a dozen frames' points and beams placed
    # by the estimate at each frame's time, seen from the last one's pose (and thinned alike).
    from mssr_drake.systems.navigation.localization import _memory_rows
    rows = []
    for scan_, ekf_ in frames[::4][:12]:
        pts, dirs, x_then, _ = localizer._frame(scan_, ekf_)
        rows.append(_memory_rows(x_then[:3], pts, dirs, float(scan_.time)))
    localizer_state = type("Memory", (), {"memory": np.vstack(rows)})()
    pose = localizer._frame(*frames[::4][:12][-1])[2][:3]
    turn, rays = localizer._memory_in_robot_frame(localizer_state, pose)
    search = lm.GlobalSearch(field).prepared()
    lm.match_global(search, turn[:40], rays=rays[:40])          # (compiled once)
    start = time.perf_counter()
    found = lm.match_global(search, turn, rays=rays)
    out["branch_and_bound"] = time.perf_counter() - start
    out["branch_and_bound_points"] = len(turn)
    out["branch_and_bound_error_m"] = float(np.hypot(*(found.pose[:2] - pose[:2])))
    return out


def building_ratio(world, known_map, repeat: int):
    from mssr_drake.diagram import build_closed_loop, make_simulator
    from mssr_drake.experiments.navigation import NAVIGATION_LOGS
    from mssr_drake.progress import show_progress

    show_progress(False)
    best = {"with the map": 0.0, "without": 0.0}
    for _ in range(repeat):
        for name in best:
            s = scenario(world, known_map if name == "with the map" else None)
            if name == "without":
                s.localization.map = None
            s.navigation.enabled = True
            loop = build_closed_loop(s, extra_logs=NAVIGATION_LOGS)
            simulator = make_simulator(s, loop)
            start = time.perf_counter()
            simulator.AdvanceTo(s.simulation_duration)
            wall = time.perf_counter() - start
            best[name] = max(best[name], simulator.get_context().get_time() / wall)
    return best


def at_rest(world, known_map, seconds=60.0):
    """The robot standing on the map for ``seconds``: the estimate's largest move from where it
    settled (after the first 5 s) and its largest error against the truth then."""
    from mssr_drake.diagram import build_closed_loop, make_simulator
    from mssr_drake.experiments.localization import truth_at_estimate_times

    s = scenario(world, known_map, goal=START)
    s.navigation.enabled = False             # the controller holds the start pose
    s.stop_at_goal = False
    s.simulation_duration = seconds
    loop = build_closed_loop(s, extra_logs=("pose_estimate",))
    simulator = make_simulator(s, loop)
    simulator.AdvanceTo(seconds)
    context = simulator.get_context()
    t = loop.loggers["ground_truth.pose"].FindLog(context).sample_times()
    truth = loop.loggers["ground_truth.pose"].FindLog(context).data().T
    est = loop.loggers["pose_estimate"].FindLog(context).data().T
    keep, tv, true_at = truth_at_estimate_times(t, truth, 1.0 / s.sensors.encoders.rate_hz)
    est = est[keep]
    settled = tv >= 5.0
    drift = np.hypot(*(est[settled, :2] - est[settled][0, :2]).T).max()
    error = np.hypot(*(est[settled, :2] - true_at[settled, :2]).T).max()
    return {"drift_m": float(drift), "error_m": float(error),
            "moved_m": float(np.hypot(*(truth[-1, :2] - truth[0, :2])))}


def route_run(use_map: bool) -> tuple[float, float]:
    """The building route once, in whichever package is first on the path (an older checkout's
    too: only what it had is used): (simulated seconds, wall seconds of AdvanceTo)."""
    from mssr_drake.diagram import build_closed_loop, make_simulator
    from mssr_drake.experiments.navigation import fit_map_to_world
    from mssr_drake.progress import show_progress
    from mssr_drake.scenario import load_scenario

    show_progress(False)
    with tempfile.TemporaryDirectory(prefix="mssr_bench_route_") as folder:
        world, known_map = make_building(Path(folder))
        s = load_scenario(scenario_name="navigate", scenario_text=[WHEELS])
        s.world = str(world)
        (s.initial_pose.x, s.initial_pose.y, s.initial_pose.theta_deg) = START
        (s.goal_pose.x, s.goal_pose.y, s.goal_pose.theta_deg) = GOAL
        s.map.origin_x = s.map.origin_y = None
        fit_map_to_world(s)
        if use_map:
            s.localization.map = str(known_map)
        s.navigation.enabled = True
        loop = build_closed_loop(s)
        simulator = make_simulator(s, loop)
        start = time.perf_counter()
        simulator.AdvanceTo(s.simulation_duration)
        return simulator.get_context().get_time(), time.perf_counter() - start


def _child(tree: Path, use_map: bool, repeat: int) -> tuple[float, float]:
    env = dict(os.environ, PYTHONPATH=str(tree), OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    out = subprocess.run([sys.executable, __file__, "--child", "map" if use_map else "none",
                          "--repeat", str(repeat)], env=env, check=True, capture_output=True,
                         text=True, cwd=tempfile.gettempdir()).stdout
    sim_s, wall_s = map(float, out.split()[-2:])
    return sim_s, wall_s


def against(other: Path, rounds: int, repeat: int) -> None:
    here = Path(__file__).resolve().parent.parent
    ratios = []
    for k in range(rounds):          # alternate which goes first: drift hits both alike
        jobs = [("this, with the map", here, True), ("other, without", other, False)]
        runs = {name: _child(tree, use_map, repeat)
                for name, tree, use_map in (jobs if k % 2 == 0 else jobs[::-1])}
        rates = {name: s_ / w_ for name, (s_, w_) in runs.items()}
        ratios.append(rates["this, with the map"] / rates["other, without"])
        print(f"round {k + 1}: " + ", ".join(f"{name} {rate:.2f} sim-s/wall-s"
                                             for name, rate in rates.items())
              + f": ratio {ratios[-1]:.3f}", flush=True)
    print(f"the building run, this ({here}) with the map against the other ({other}) without: "
          f"median ratio {statistics.median(ratios):.3f} (floor: >= 0.9), range "
          f"{min(ratios):.3f}-{max(ratios):.3f}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--frames", type=int, default=120)
    parser.add_argument("--against", type=Path, default=None, metavar="CHECKOUT")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--child", choices=("map", "none"), default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child is not None:
        print(*max((route_run(args.child == "map") for _ in range(args.repeat)),
                   key=lambda r: r[0] / r[1]))
        return 0
    if args.against is not None:
        against(args.against.resolve(), args.rounds, args.repeat)
        return 0
    with tempfile.TemporaryDirectory(prefix="mssr_bench_loc_") as folder:
        world, known_map = make_building(Path(folder))
        localizer, frames = record_frames(world, known_map, args.frames)
        time_tracking(localizer, frames[:5])     # (compiled once)
        tracking = time_tracking(localizer, frames) * 1000
        print(f"tracking update ({len(tracking)} frames of a run across the building, one "
              f"core): median {statistics.median(tracking):.2f} ms, p95 "
              f"{np.percentile(tracking, 95):.2f} ms (floor: median <= 5 ms)")
        g = time_global(localizer, frames)
        print(f"particle filter update: {1000 * g[10_000]:.1f} ms at 10^4 particles, "
              f"{1000 * g[100_000]:.1f} ms at 10^5 (AMCL / Beluga, published: ~8 and ~80 ms, "
              "one thread; not measured here)")
        print(f"global branch-and-bound search of the whole 31 m x 51 m map, every heading: "
              f"{1000 * g['branch_and_bound']:.0f} ms")
        rest = at_rest(world, known_map)
        print(f"at rest for 60 s: the estimate moved at most {1000 * rest['drift_m']:.2f} mm, "
              f"its error at most {1000 * rest['error_m']:.2f} mm (the robot moved "
              f"{1000 * rest['moved_m']:.2f} mm)")
        speed = building_ratio(world, known_map, args.repeat)
        ratio = speed["with the map"] / speed["without"]
        print(f"the building run (the same route, 2% wheel errors): with the map "
              f"{speed['with the map']:.2f}, without {speed['without']:.2f} simulated s per "
              f"wall s: {ratio:.2f}x (best of {args.repeat})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
