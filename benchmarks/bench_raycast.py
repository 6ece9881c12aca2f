"""Benchmark: the ray caster and the projection on a full LMS sweep, against Open3D.

In one run, on the same world (models/worlds/lab.sdf: 60 boxes, cylinders and
spheres read from the SceneGraph) and the same rays:

- ours: the scanner's own path (``cast_frames``: every beam at its own pitch, walking
  the world's grid, on every core for a whole sweep), and the plain-fan path
  (``cast_fans``: a fan broad phase, exact tests);
- Open3D's ``RaycastingScene`` (Embree) on the same primitives as triangle
  meshes (cylinders and spheres faceted), with its build time apart;
- the projection of the sweep's frames into the height-band grid.

    pip install -r benchmarks/requirements.txt     # open3d-cpu, for this script only
    python benchmarks/bench_raycast.py [--repeats 5]

Goals (issue 3): at least 2 M rays/s, and a full sweep plus projection in under 0.5 s; (issue
14) in a building of thousands of boxes made by ``mssr world from-map``, at least 1.0x Open3D
on one thread; (issue 26) in the lab, the scanner's path at least 0.5x Open3D, both on every
core (the median of ``--repeats`` interleaved rounds' ratios, each side's best of
ROUND_CALLS calls in each).
"""

import argparse
import time

import numba
import numpy as np

from mssr_drake.lms import beam_angles, beam_time_offsets, encode_ranges, frame_period, sweep_pitch
from mssr_drake.messages import LaserScan, OccupancyGrid
from mssr_drake.raycast import BOX, CYLINDER, HALFSPACE, SPHERE, cast_fans
from mssr_drake.scenario import LaserScannerParams, MapParams
from mssr_drake.systems.navigation.projection_math import integrate_frame
from mssr_drake.systems.station.scanner_math import cast_frames
from mssr_drake.world import load_robot_geometry, load_world, resolve_world_path
from peers import import_peer

POSE = np.array([1.0, 1.0, 0.5])
#: Calls per side in each interleaved round of the lab's comparison (the best of them).
ROUND_CALLS = 10


def sweep(params: LaserScannerParams):
    """Per-beam pitch (F, A) and times of one stationary sweep."""
    angles = beam_angles(params)
    period = frame_period(params)
    F = params.sweep_frames
    times = np.arange(F)[:, None] * period + beam_time_offsets(params)[None, :]
    pitch = np.stack([sweep_pitch(params, times[k], k) for k in range(F)])
    return angles, times, pitch


def best(fn, repeats):
    times, out = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
    return min(times), float(np.median(times)), out


def open3d_scene(world):
    o3d, _ = import_peer("open3d", "open3d-cpu")
    scene = o3d.t.geometry.RaycastingScene()
    prims = world.primitives
    for b in range(len(prims)):
        h = prims.half[b]
        if prims.kind[b] == BOX:
            mesh = o3d.geometry.TriangleMesh.create_box(*(2 * h))
            mesh.translate(-h)
        elif prims.kind[b] == CYLINDER:
            mesh = o3d.geometry.TriangleMesh.create_cylinder(h[0], 2 * h[2], resolution=96)
        elif prims.kind[b] == SPHERE:
            mesh = o3d.geometry.TriangleMesh.create_sphere(h[0], resolution=48)
        elif prims.kind[b] == HALFSPACE:
            mesh = o3d.geometry.TriangleMesh.create_box(100, 100, 0.01)
            mesh.translate([-50, -50, -0.01])
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = prims.R_WG[b], prims.p_WG[b]
        mesh.transform(T)
        scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
    return scene


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    if args.repeats < 1:
        parser.error(f"--repeats must be at least 1, not {args.repeats}")
    world = load_world(resolve_world_path("lab"))
    geometry = load_robot_geometry()
    print(f"world: {world.path.name}, {len(world)} primitives; robot at {POSE.tolist()}; "
          f"best (median) of {args.repeats}")
    o3d, why_not = import_peer("open3d", "open3d-cpu")
    has_open3d = o3d is not None
    if not has_open3d:
        print(f"Open3D left out: {why_not}")

    header = (f"{'sweep':>14s} {'rays':>7s} | {'ours per-beam':>14s} {'ours fans':>10s} "
              f"{'Open3D':>10s} {'ours/O3D':>9s} | {'agree<1cm':>9s} | {'projection':>11s} "
              f"{'sweep+proj':>10s}")
    print(header)
    print(" " * 23 + "|   M rays/s (best, median)          |")
    for fov, res, frames in [(180.0, 1.0, 81), (100.0, 0.25, 141)]:
        params = LaserScannerParams(field_of_view_deg=fov, angular_resolution_deg=res,
                                    sweep_frames=frames, sweep_duration=20.0, baud_rate=500000,
                                    mode="sweep")
        angles, times, pitch = sweep(params)
        F, A = pitch.shape
        poses = np.broadcast_to(POSE, (F, A, 3))
        t_ours, m_ours, (ranges, hit, origins, directions) = best(
            lambda: cast_frames(world, poses, pitch, angles, geometry, 8.0), args.repeats)
        # The plain-fan path: each frame at its middle beam's pitch.
        mid = pitch[:, A // 2]
        o_mid = origins[:, A // 2]
        c, s = np.cos(POSE[2]), np.sin(POSE[2])
        forward = (np.cos(mid)[:, None] * np.array([c, s, 0])
                   + np.sin(mid)[:, None] * np.array([0, 0, 1.0]))
        right = np.tile([s, -c, 0.0], (F, 1))
        t_fan, m_fan, _ = best(lambda: cast_fans(world.primitives, o_mid, right, forward, angles,
                                                 max_range=16.0), args.repeats)
        n = F * A
        if has_open3d:
            build_start = time.perf_counter()
            scene = open3d_scene(world)
            build = time.perf_counter() - build_start
            rays = o3d.core.Tensor(np.concatenate([origins.reshape(-1, 3),
                                                   directions.reshape(-1, 3)],
                                                  axis=1).astype(np.float32))
            # interleaved rounds, each side's best of ROUND_CALLS in each (a slow spell of
            # the machine falls on both): the ratio is the median of the rounds'
            ratios, ours_t, o3d_t = [], [], []
            for _ in range(args.repeats):
                t_a, _, _ = best(lambda: cast_frames(world, poses, pitch, angles, geometry, 8.0),
                                 ROUND_CALLS)
                t_b, _, result = best(lambda: scene.cast_rays(rays), ROUND_CALLS)
                ours_t.append(t_a)
                o3d_t.append(t_b)
                ratios.append(t_b / t_a)
            t_ours, m_ours = min(t_ours, *ours_t), float(np.median(ours_t))
            t_hit = result["t_hit"].numpy().reshape(F, A).astype(float)
            ours = np.where(ranges <= 16.0, ranges, np.inf)
            both = np.isfinite(ours) & np.isfinite(t_hit)
            agree = np.mean((np.isfinite(ours) == np.isfinite(t_hit))
                            & (~both | (np.abs(ours - t_hit) < 0.01)))
        row = f"{fov:5.0f}°/{res:<4g}×{F:3d} {n:7d} | " \
              f"{n / t_ours / 1e6:6.2f} ({n / m_ours / 1e6:5.2f}) " \
              f"{n / t_fan / 1e6:10.2f} "
        if has_open3d:
            row += (f"{n / min(o3d_t) / 1e6:10.2f} {np.median(ratios):8.2f}x | "
                    f"{100 * agree:8.2f}% | ")
        else:
            build = float("nan")
            row += f"{'-':>10s} {'-':>9s} | {'-':>9s} | "
        # Projection of every frame into the grid (sensor model included).
        reflective = np.where(hit >= 0, world.reflective[np.maximum(hit, 0)], False)
        words, measured, level = encode_ranges(ranges, reflective, params)
        scans = [LaserScan(frame=k, time=float(times[k, -1]), sweep_frame=True, angles=angles,
                           beam_times=times[k], pitch=pitch[k], words=words[k],
                           ranges=measured[k], reflector=level[k]) for k in range(F)]
        pose_rows = np.broadcast_to(POSE, (A, 3))

        def project():
            grid = OccupancyGrid.empty((-2.5, -2.5), 0.05, 14.0, 12.0)
            points = 0
            for scan in scans:
                pts, _ = integrate_frame(grid, scan, pose_rows, geometry, MapParams(),
                                         max_range=8.0)
                points += int(np.isfinite(pts[:, 0]).sum())
            return points

        t_proj, _, points = best(project, args.repeats)
        row += f"{points / t_proj / 1e6:6.2f} Mpt/s {t_ours + t_proj:8.3f} s"
        print(row)
        if has_open3d:
            print(f"{'':23s}  (Open3D scene build {build * 1000:.0f} ms, not counted; both "
                  f"on every core: ours, the grid's walk on {numba.get_num_threads()} threads; "
                  f"ours/O3D the median of {args.repeats} interleaved rounds' ratios, "
                  f"{min(ratios):.2f}-{max(ratios):.2f})")
    print("goals: >= 2 M rays/s; a full sweep plus projection < 0.5 s; (issue 26) ours per-beam "
          ">= 0.5x Open3D, both on every core")
    if has_open3d:
        building(args, geometry)


#: Where the robot sweeps in the building (x, y, θ): in a room, in the corridor.
BUILDING_POSES = {"room": (-8.0, 3.0, 0.4), "corridor": (0.0, -20.0, 1.5708)}


def building(args, geometry):
    """Issue 14: a 30 m × 50 m floor plan (rooms, doors, a corridor, desks, columns and a
    SLAM map's speckle: thousands of boxes) made a world by ``mssr world from-map``, one
    sweep (180°/1° × 81) from each pose; ours (the grid walk, one thread) against Open3D
    on one thread (``nthreads=1``) on the same rays, interleaved rounds, the ratio the
    median of the rounds' (and Open3D on every core beside it)."""
    import tempfile
    from pathlib import Path

    from mssr_drake.map_world import sample_floor_plan, world_from_map
    from mssr_drake.maps import save_image_map
    from mssr_drake.raycast import cast_rays

    o3d, _ = import_peer("open3d", "open3d-cpu")
    with tempfile.TemporaryDirectory() as tmp:
        save_image_map(sample_floor_plan(30.0, 50.0, 0.05, speckle=2500), Path(tmp) / "plan",
                       0.05, (-15.5, -25.5, 0.0))
        made = world_from_map(Path(tmp) / "plan.yaml", Path(tmp) / "world")
        start = time.perf_counter()
        world = load_world(Path(tmp) / "world" / "world.sdf")
        load = time.perf_counter() - start
    start = time.perf_counter()
    world.primitives.grid()
    index = time.perf_counter() - start
    scene = open3d_scene(world)
    print(f"\nbuilding: {made['boxes']} boxes from a 30 m x 50 m map at 5 cm (from-map "
          f"{made['seconds']:.1f} s, load {load:.1f} s, grid {index * 1000:.0f} ms); "
          f"{args.repeats * 2 + 1} interleaved rounds")
    print(f"{'pose':>9s} {'rays':>6s} | {'ours':>7s} {'O3D 1 thread':>12s} {'ours/O3D':>8s} | "
          f"{'ours all cores':>14s} {'O3D all cores':>13s} | {'agree<1cm':>9s} | "
          f"{'scanner path':>12s}")
    params = LaserScannerParams(field_of_view_deg=180.0, angular_resolution_deg=1.0,
                                sweep_frames=81, sweep_duration=20.0, baud_rate=500000)
    angles, _, pitch = sweep(params)
    F, A = pitch.shape
    for name, pose in BUILDING_POSES.items():
        poses = np.broadcast_to(np.array(pose), (F, A, 3))
        t_path, _, (ranges, _, origins, directions) = best(
            lambda: cast_frames(world, poses, pitch, angles, geometry, 8.0), args.repeats)
        O, D = origins.reshape(-1, 3), directions.reshape(-1, 3)
        rays = o3d.core.Tensor(np.concatenate([O, D], axis=1).astype(np.float32))
        ratios, ours_t, o3d_t = [], [], []
        for _ in range(args.repeats * 2 + 1):
            a = time.perf_counter()
            cast_rays(world.primitives, O, D, max_range=16.0, parallel=False)
            b = time.perf_counter()
            result = scene.cast_rays(rays, nthreads=1)
            c = time.perf_counter()
            ours_t.append(b - a)
            o3d_t.append(c - b)
            ratios.append((c - b) / (b - a))
        t_all, _, _ = best(lambda: scene.cast_rays(rays), args.repeats)
        t_ours_all, _, _ = best(lambda: cast_rays(world.primitives, O, D, max_range=16.0,
                                                  parallel=True), args.repeats)
        t_hit = result["t_hit"].numpy().astype(float)
        ours = np.where(ranges.ravel() <= 16.0, ranges.ravel(), np.inf)
        t_hit = np.where(t_hit <= 16.0, t_hit, np.inf)
        both = np.isfinite(ours) & np.isfinite(t_hit)
        agree = np.mean((np.isfinite(ours) == np.isfinite(t_hit))
                        & (~both | (np.abs(ours - t_hit) < 0.01)))
        n = O.shape[0]
        print(f"{name:>9s} {n:6d} | {n / min(ours_t) / 1e6:7.2f} {n / min(o3d_t) / 1e6:12.2f} "
              f"{np.median(ratios):7.2f}x | {n / t_ours_all / 1e6:14.2f} {n / t_all / 1e6:13.2f} | "
              f"{100 * agree:8.2f}% | "
              f"{n / t_path / 1e6:9.2f} M/s")
    print("           (M rays/s, best of the rounds; ours/O3D: the median of the rounds' "
          "ratios; goal >= 1.0x on one thread)")


if __name__ == "__main__":
    main()
