"""One stationary 3D sweep into a navigation map (`mssr map`), and fig. 4–5
(`mssr experiment fig5`).

Both run the station (the plant standing still, the tilting scanner casting
against the world) and the navigation diagram's HeightBandProjector, then
save what the projector built.
"""

import copy
import math
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np

from mssr_drake.diagram import advance, build_closed_loop, make_simulator
from mssr_drake.diagram_svg import diagram_svg
from mssr_drake.lms import frame_period
from mssr_drake.maps import save_map
from mssr_drake.messages import OccupancyGrid, PointCloud
from mssr_drake.plotting import draw_pose, plt, save_map_png
from mssr_drake.results import save_figure, write_bytes_atomic, write_json, write_text_atomic
from mssr_drake.scenario import Scenario, ScenarioError, load_scenario
from mssr_drake.viz import sweep_replay_html
from mssr_drake.world import World, load_world, resolve_world_path, robot_collisions


def mapping_scenario(scenario: Scenario, world: str, pose_deg) -> Scenario:
    """``scenario`` made into one stationary sweep in ``world`` from ``pose_deg`` (x, y, θ°).

    The grid covers the world's bounds (plus 1 m) unless the scenario fixes its origin.
    """
    s = copy.deepcopy(scenario)
    s.world = str(world)
    s.initial_pose.x, s.initial_pose.y, s.initial_pose.theta_deg = map(float, pose_deg)
    s.goal_pose = copy.deepcopy(s.initial_pose)        # the controller holds the robot still
    s.stop_at_goal = False
    # The projector takes a frame in at its next update, one period later.
    if s.scanner.mode == "fixed":
        s.simulation_duration = 1.5 * frame_period(s.scanner)       # one frame
    else:
        s.simulation_duration = s.scanner.sweep_start_time + s.scanner.sweep_duration \
            + 1.5 * frame_period(s.scanner)
    if s.map.origin_x is None or s.map.origin_y is None:
        from mssr_drake.experiments.navigation import fit_map_to_world

        fit_map_to_world(s)
    return s


def check_pose(world: World, pose_deg, world_path) -> None:
    """Refuses a pose that is not finite, outside the world, or where the robot's collision
    geometry (from its SDF) would overlap the world's (SceneGraph's penetration query)."""
    pose = np.asarray(pose_deg, float)
    if pose.shape != (3,) or not np.all(np.isfinite(pose)):
        raise ScenarioError(f"pose {tuple(pose_deg)}: must be three finite numbers x, y, θ°")
    lo, hi = world.xy_bounds()
    if not (lo[0] <= pose[0] <= hi[0] and lo[1] <= pose[1] <= hi[1]):
        raise ScenarioError(
            f"pose ({pose[0]:g}, {pose[1]:g}, {pose[2]:g}°): outside the world "
            f"(x in [{lo[0]:g}, {hi[0]:g}], y in [{lo[1]:g}, {hi[1]:g}])")
    hits = robot_collisions(world_path, [pose[0], pose[1], math.radians(pose[2])])
    if hits:
        name, part, depth = hits[0]
        b = world.names.index(name) if name in world.names else -1
        link = f" (link '{world.links[b]}')" if b >= 0 else ""
        raise ScenarioError(
            f"pose ({pose[0]:g}, {pose[1]:g}, {pose[2]:g}°): the robot would stand inside "
            f"'{name}'{link}: its {part.split('::')[-1]} overlaps it by {100 * depth:.0f} cm")


class Sweep(NamedTuple):
    """A stationary sweep's result (:func:`run_sweep`)."""

    grid: OccupancyGrid
    cloud: PointCloud
    #: How long it took [s, wall clock].
    wall_s: float
    #: The diagram it ran, drawn (diagram.svg).
    diagram_svg: str
    #: With ``bag``: what :func:`~mssr_drake.experiments.bag.write_bag` writes; else None.
    bag: dict | None = None


def run_sweep(scenario: Scenario, *, label: str = "3D sweep", bag: bool = False) -> Sweep:
    """Simulates ``scenario`` (a mapping scenario) (``label`` names it on the progress bar,
    ``bag``: keep what a rosbag2 bag of it needs)."""
    from mssr_drake.experiments.bag import MakeBaggedLoop, bag_record

    start = time.perf_counter()
    loop, bag_loggers = MakeBaggedLoop(scenario) if bag else (build_closed_loop(scenario), None)
    drawing = diagram_svg(loop.diagram, title=f"mssr {label}")
    simulator = make_simulator(scenario, loop)
    advance(simulator, scenario.simulation_duration, label=label)
    context = simulator.get_context()
    nav_context = loop.navigation.GetMyContextFromRoot(context)
    grid = loop.navigation.GetOutputPort("navigation_map").Eval(nav_context)
    cloud = loop.navigation.GetOutputPort("point_cloud").Eval(nav_context)
    record = bag_record(loop, context, bag_loggers) if bag else None
    return Sweep(grid, cloud, time.perf_counter() - start, drawing, record)


def write_cloud(path: Path, cloud: PointCloud) -> Path:
    import io

    buffer = io.BytesIO()
    np.savez_compressed(buffer, points_W=cloud.points_W, frame=cloud.frame,
                        in_band=cloud.in_band, reflector=cloud.reflector)
    return write_bytes_atomic(path, buffer.getvalue())


def map_summary(scenario: Scenario, grid: OccupancyGrid, cloud: PointCloud, wall: float) -> dict:
    return {
        "world": str(scenario.world),
        "pose": [scenario.initial_pose.x, scenario.initial_pose.y, scenario.initial_pose.theta_deg],
        "frames": int(cloud.frames),
        "points": int(cloud.points_W.shape[0]),
        "points_in_band": int(cloud.in_band.sum()),
        "reflector_points": int(np.sum(cloud.reflector > 0)),
        "height_band_m": [scenario.map.height_band_min, scenario.map.height_band_max],
        "occupied_cells": int(grid.occupied().sum()),
        "free_cells": int(grid.known_free().sum()),
        "unknown_cells": int(grid.hits.size - grid.occupied().sum() - grid.known_free().sum()),
        "band_layers": grid.layers,
        "resolution_m": grid.resolution,
        "grid_origin_m": grid.origin.tolist(),
        "grid_shape": list(grid.shape),
        "hit_threshold": grid.hit_threshold,
        "scanner": {"field_of_view_deg": scenario.scanner.field_of_view_deg,
                    "angular_resolution_deg": scenario.scanner.angular_resolution_deg,
                    "mode": scenario.scanner.mode,
                    "sweep_frames": scenario.scanner.sweep_frames,
                    "sweep_duration_s": scenario.scanner.sweep_duration},
        "wall_time_s": wall,
        # the world's one parse in this run [s] (every part of the run shares it)
        "world_load_s": load_world(resolve_world_path(scenario.world)).load_seconds,
    }


def run_map(out: str | Path, *, world: str, pose_deg, scenario_file=None, scenario_name=None,
            overrides=(), bag: bool = False) -> dict:
    """`mssr map`: one stationary sweep from ``pose_deg``; map, cloud, replay, diagram,
    summary (``bag``: the sweep as a rosbag2 bag too, ``out``/run/; docs/rosbag.md)."""
    out = Path(out)
    if bag:
        from mssr_drake.rosbag import require_rosbags

        require_rosbags()
    world_path = resolve_world_path(world)
    base = load_scenario(filename=scenario_file, scenario_name=scenario_name,
                         scenario_text=list(overrides))
    world_model = load_world(world_path)
    check_pose(world_model, pose_deg, world_path)
    if base.scanner.mode == "fixed" and base.map.frames == "sweep":
        raise ScenarioError("scanner.mode fixed makes no 3D sweep; for a 2D map of fixed-pitch "
                            "frames set map: {frames: all}")
    if (base.map.origin_x is None) and (base.map.width, base.map.height) != (20.0, 20.0):
        raise ScenarioError("map.width and map.height need map.origin_x and map.origin_y "
                            "(without them the map covers the world's bounds)")
    scenario = mapping_scenario(base, world_path, pose_deg)
    sweep = run_sweep(scenario, label="map: 3D sweep", bag=bag)
    grid, cloud = sweep.grid, sweep.cloud
    save_map(grid, out / "map")
    pose = scenario.initial_pose.to_vector()
    save_map_png(grid, out / "map.png", title=f"{world_path.stem}: navigation map "
                 f"({scenario.map.height_band_min:g} < z < {scenario.map.height_band_max:g} m)",
                 extra=lambda ax: draw_pose(ax, pose[0], pose[1], pose[2], color="tab:red",
                                            length=0.4))
    write_cloud(out / "cloud.npz", cloud)
    sweep_replay_html(world_model, cloud, pose, out / "scan3d.html",
                      band=(scenario.map.height_band_min, scenario.map.height_band_max))
    write_text_atomic(out / "diagram.svg", sweep.diagram_svg)
    summary = map_summary(scenario, grid, cloud, sweep.wall_s)
    summary["files"] = ["map.pgm", "map.yaml", "map.png", "cloud.npz", "scan3d.html",
                        "diagram.svg"]
    if bag:
        from mssr_drake.experiments.bag import write_bag_folder

        summary["bag"] = write_bag_folder(sweep.bag, out, scenario)
        summary["files"].append(f"{summary['bag']['folder']}/run.mcap")
    write_json(out / "summary.json", summary)
    return summary


# ---------------------------------------------------------------------------
# Fig. 4–5


FIG5_WORLD = "arch_corridor"
FIG5_POSE = (0.0, 0.0, 90.0)   # fig. 13's start, facing the goal (0, 7) and the arch
#: A single 2D scan at the mount's height: the scanner at fixed pitch 0°, and
#: the map made of the returns in its own plane (0.40 m ± 0.1 m).
SCAN_2D_BAND = (0.3, 0.5)


def _primitive_cells(grid: OccupancyGrid, world: World, name_part: str) -> np.ndarray:
    """The grid cells (mask) whose centres lie over the named primitives' footprints."""
    xs, ys = grid.cell_centres()
    X, Y = np.meshgrid(xs, ys)
    mask = np.zeros(grid.shape, bool)
    prims = world.primitives
    for b, name in enumerate(world.names):
        if name_part not in name:
            continue
        p = np.stack([X - prims.p_WG[b, 0], Y - prims.p_WG[b, 1], np.zeros_like(X)], axis=-1)
        local = p @ prims.R_WG[b]
        mask |= ((np.abs(local[..., 0]) <= prims.half[b, 0])
                 & (np.abs(local[..., 1]) <= prims.half[b, 1]))
    return mask


def _dilate(mask: np.ndarray, cells: int) -> np.ndarray:
    grown = mask.copy()
    for _ in range(cells):
        step = grown.copy()
        step[1:] |= grown[:-1]
        step[:-1] |= grown[1:]
        step[:, 1:] |= grown[:, :-1]
        step[:, :-1] |= grown[:, 1:]
        grown = step
    return grown


def crossbar_only_cells(grid: OccupancyGrid, world: World) -> np.ndarray:
    """The cells of the crossbar (its footprint and the cells its faces border, where the
    returns from its faces fall), less those of the posts: what only the 3D scan can see."""
    crossbar = _dilate(_primitive_cells(grid, world, "crossbar"), 1)
    return crossbar & ~_dilate(_primitive_cells(grid, world, "post"), 2)


def _plot_frames(cloud: PointCloud, path: Path, *, band_only: bool, band, title: str) -> Path:
    fig, ax = plt.subplots(figsize=(7, 6))
    pts = cloud.points_W
    if band_only:
        out = ~cloud.in_band
        ax.scatter(pts[out, 0], pts[out, 1], s=1, c="0.8", label="outside the band")
        sc = ax.scatter(pts[cloud.in_band, 0], pts[cloud.in_band, 1], s=3,
                        c=cloud.frame[cloud.in_band], cmap="plasma",
                        label=f"in the band {band[0]:g} < z < {band[1]:g} m")
        fig.colorbar(sc, ax=ax, label="frame (pitch step)")
        ax.legend(fontsize=8, loc="upper right")
    else:
        sc = ax.scatter(pts[:, 0], pts[:, 1], s=1, c=pts[:, 2], cmap="viridis", vmin=0, vmax=2.5)
        fig.colorbar(sc, ax=ax, label="z [m]")
    ax.set_aspect("equal")
    ax.set_xlabel("X [m]")
    ax.set_ylabel("Y [m]")
    ax.set_title(title)
    return save_figure(fig, path)


def _plot_sum(grid: OccupancyGrid, path: Path, title: str) -> Path:
    ny, nx = grid.shape
    extent = [grid.origin[0], grid.origin[0] + nx * grid.resolution,
              grid.origin[1], grid.origin[1] + ny * grid.resolution]
    fig, ax = plt.subplots(figsize=(7, 6))
    im = ax.imshow(np.where(grid.hits > 0, grid.hits, np.nan), origin="lower", extent=extent,
                   cmap="magma_r", interpolation="nearest")
    fig.colorbar(im, ax=ax, label="in-band returns per cell (the sum of the frames)")
    ax.set_xlabel("X [m]")
    ax.set_ylabel("Y [m]")
    ax.set_title(title)
    return save_figure(fig, path)


def _plot_cloud(cloud: PointCloud, path: Path, title: str) -> Path:
    fig = plt.figure(figsize=(8, 6.5))
    ax = fig.add_subplot(projection="3d")
    pts = cloud.points_W
    keep = pts[:, 2] > 0.02  # the floor returns clutter the view
    sc = ax.scatter(pts[keep, 0], pts[keep, 1], pts[keep, 2], s=1, c=pts[keep, 2], cmap="viridis")
    fig.colorbar(sc, ax=ax, label="z [m]", shrink=0.7)
    ax.set_xlabel("X [m]")
    ax.set_ylabel("Y [m]")
    ax.set_zlabel("Z [m]")
    ax.view_init(elev=25, azim=-120)
    ax.set_title(title)
    return save_figure(fig, path)


def run_fig5(out: str | Path, *, scenario_file=None, overrides=()) -> dict:
    """Fig. 4–5 in the arch corridor: the frames, the band, their sum, the cloud; 3D vs 2D map."""
    out = Path(out)
    world_path = resolve_world_path(FIG5_WORLD)
    world = load_world(world_path)
    base = load_scenario(filename=scenario_file, scenario_text=list(overrides))
    scenario_3d = mapping_scenario(base, world_path, FIG5_POSE)
    sweep_3d = run_sweep(scenario_3d, label="fig5 3D sweep")
    grid_3d, cloud_3d = sweep_3d.grid, sweep_3d.cloud

    scenario_2d = copy.deepcopy(scenario_3d)
    scenario_2d.scanner.mode = "fixed"
    scenario_2d.scanner.fixed_pitch_deg = 0.0
    scenario_2d.map.height_band_min, scenario_2d.map.height_band_max = SCAN_2D_BAND
    scenario_2d.map.frames = "all"
    scenario_2d.map.hit_threshold = 1           # one scan: one return per cell is all there is
    scenario_2d.map.layer_height = SCAN_2D_BAND[1] - SCAN_2D_BAND[0]   # the scan's one plane
    scenario_2d.map.max_unseen_gap = scenario_2d.map.layer_height
    scenario_2d.simulation_duration = 1.5 * frame_period(scenario_2d.scanner)
    sweep_2d = run_sweep(scenario_2d, label="fig5 2D scan")
    grid_2d, cloud_2d = sweep_2d.grid, sweep_2d.cloud

    band = (scenario_3d.map.height_band_min, scenario_3d.map.height_band_max)
    figures = [
        _plot_frames(cloud_3d, out / "fig5a_frames.png", band_only=False, band=band,
                     title=f"Fig. 5a: the {cloud_3d.frames} frames of one 3D sweep (top view)"),
        _plot_frames(cloud_3d, out / "fig5b_band.png", band_only=True, band=band,
                     title="Fig. 5b: the frames' points in the height band"),
        _plot_sum(grid_3d, out / "fig5c_sum.png", "Fig. 5c: the sum of the marked frames"),
        _plot_cloud(cloud_3d, out / "fig4_cloud.png", "Fig. 4: the 3D point cloud"),
    ]
    pose = scenario_3d.initial_pose.to_vector()
    cross = crossbar_only_cells(grid_3d, world)

    def mark(ax):
        draw_pose(ax, pose[0], pose[1], pose[2], color="tab:red", length=0.4)
        ys, xs = np.nonzero(cross)
        cx, cy = grid_3d.cell_centres()
        ax.plot(cx[xs], cy[ys], "s", ms=2, mfc="none", mec="tab:blue", alpha=0.4,
                label="under the crossbar")

    figures.append(save_map_png(grid_3d, out / "map_3d.png", extra=mark,
                                title="Navigation map from the 3D sweep (0.8 < z < 1.2 m)"))
    figures.append(save_map_png(grid_2d, out / "map_2d.png", extra=mark,
                                title="Map from a single 2D scan at 0.40 m"))
    save_map(grid_3d, out / "map_3d")
    save_map(grid_2d, out / "map_2d")
    write_cloud(out / "cloud.npz", cloud_3d)
    sweep_replay_html(world, cloud_3d, pose, out / "scan3d.html", band=band)
    write_text_atomic(out / "diagram.svg", sweep_3d.diagram_svg)     # (the 2D scan's: the same)
    summary = {
        "experiment": "fig5",
        "world": str(world_path),
        "pose": list(FIG5_POSE),
        "crossbar_cells": int(cross.sum()),
        "crossbar_cells_occupied_3d": int(np.sum(cross & grid_3d.occupied())),
        "crossbar_cells_occupied_2d": int(np.sum(cross & grid_2d.occupied())),
        "post_cells_occupied_2d": int(np.sum(_dilate(_primitive_cells(grid_2d, world, "post"), 1)
                                             & grid_2d.occupied())),
        "map_3d": map_summary(scenario_3d, grid_3d, cloud_3d, sweep_3d.wall_s),
        "map_2d": map_summary(scenario_2d, grid_2d, cloud_2d, sweep_2d.wall_s),
        "figures": [p.name for p in figures],
        "diagram": "diagram.svg",
    }
    summary["map_2d"]["height_band_m"] = list(SCAN_2D_BAND)
    write_json(out / "summary.json", summary)
    return summary
