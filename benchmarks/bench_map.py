"""The navigation map at building scale (issue 14, part 3): one laser frame into a map of
10⁶–10⁷ cells, against copying the whole map per frame (what the projector did before
its map was tiled).

The projector's state is immutable between updates (Drake's copies of the state share its
arrays): each new frame makes the next map. A dense map must be copied whole for that; the
tiled one (:class:`mssr_drake.messages.OccupancyGrid`, tiles of 64 × 64 cells) copies only
the tiles the frame touches. For each map size this measures, in one run, interleaved:

- ``frame``: ``copy()``, :func:`integrate_frame` of a 361-beam frame at 8 m range, ``frozen()``
  on the tiled map (the projector's update);
- ``dense copy``: copying a dense map of the same cells and band layers (the old update
  paid this on top of the frame);
- ``occupied``: the planner's read of the whole map's occupied cells (once per grid
  state it looks at, 1 Hz);
- the memory the tiles take after the robot has driven 20 m through the map, against
  the dense map's;
- ``plan``: :func:`plan_on_grid` across a building of 5 m rooms with 1 m doors, corner to
  corner, on the same sizes (A* visits most of the map on such a route).

    python benchmarks/bench_map.py [--repeat 5]
    PYTHONPATH=OTHER_CHECKOUT python benchmarks/bench_map.py   # the same on another tree

(It runs on the trees before the tiled map too, where a frame's update copied the dense
map: there ``frame`` includes that copy.)
"""

import argparse
import math
import time

import numpy as np

from mssr_drake import messages
from mssr_drake.messages import LaserScan, OccupancyGrid
from mssr_drake.scenario import MapParams
from mssr_drake.systems.navigation.planner_math import plan_on_grid
from mssr_drake.systems.navigation.projection_math import integrate_frame
from mssr_drake.world import load_robot_geometry

#: (name, side [m], resolution [m]): 10⁶, 6 × 10⁶ and 1.1 × 10⁷ cells
SIZES = [("50 m x 50 m at 5 cm", 50.0, 0.05), ("50 m x 50 m at 2 cm", 50.0, 0.02),
         ("100 m x 100 m at 3 cm", 100.0, 0.03)]


def frame(rng, pitch_deg: float, k: int) -> LaserScan:
    """A 180°/0.5° frame with returns 1–8 m away, tilted ``pitch_deg``."""
    angles = np.radians(np.arange(361) * 0.5)
    ranges = rng.uniform(1.0, 8.0, angles.size)
    return LaserScan(frame=k, time=0.1 * k, sweep_frame=True, angles=angles,
                     beam_times=np.full(angles.size, 0.1 * k),
                     pitch=np.radians(np.full(angles.size, pitch_deg)),
                     words=np.round(ranges * 1000).astype(np.uint16), ranges=ranges,
                     reflector=np.zeros(angles.size, np.uint8))


def set_hits(grid: OccupancyGrid, hits: np.ndarray) -> None:
    if hasattr(grid, "set_counts"):
        grid.set_counts(hits=hits)
    else:                                    # (a tree before the tiled map)
        grid.hits[:] = hits


def building_grid(side: float, resolution: float) -> OccupancyGrid:
    """``side`` × ``side`` of 5 m rooms, walls one cell thick, a 1 m door in each wall."""
    grid = OccupancyGrid.empty((0.0, 0.0), resolution, side, side)
    xs, ys = grid.cell_centres()
    hits = np.zeros(grid.shape, np.int64)
    doors_x = (np.abs((xs % 5.0) - 2.5) < 0.5)
    doors_y = (np.abs((ys % 5.0) - 2.5) < 0.5)
    for w in np.arange(5.0, side, 5.0):
        col = np.flatnonzero(np.abs(xs - w) <= resolution / 2 + 1e-9)[:1]
        row = np.flatnonzero(np.abs(ys - w) <= resolution / 2 + 1e-9)[:1]
        hits[~doors_y, col[0]] = 5
        hits[row[0], ~doors_x] = 5
    set_hits(grid, hits)
    return grid


def best(f, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        f()
        times.append(time.perf_counter() - start)
    return min(times)


try:                                         # (a tree before the known map's bound)
    from mssr_drake.systems.navigation.planner_math import goal_field
except ImportError:
    goal_field = None


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    geometry = load_robot_geometry()
    params = MapParams()
    rng = np.random.default_rng(0)
    small = building_grid(10.0, 0.05)        # (the compiled search loaded before it is timed)
    plan_on_grid(small, np.zeros((0, 2)), (1.0, 1.0), (8.0, 8.0, 0.0), robot_radius=0.37,
                 margin=0.3)
    tile = getattr(messages, "TILE", None)
    print(f"one 361-beam frame into the map (best of {args.repeat}); "
          + (f"tiles of {tile} x {tile}" if tile else "a dense map"))
    for name, side, resolution in SIZES:
        grid = OccupancyGrid.empty((-side / 2, -side / 2), resolution, side, side,
                                   params.hit_threshold,
                                   band=(params.height_band_min, params.height_band_max),
                                   layer_height=params.layer_height).frozen()
        # 20 m of driving along x, a frame every 10 cm, turning the scanner's pitch
        for k in range(200):
            pose = np.array([[-10.0 + 0.1 * k, 0.0, 0.0]])
            scan = frame(rng, 2.0 + 8.0 * math.sin(0.3 * k), k)
            g = grid.copy()
            integrate_frame(g, scan, pose, geometry, params, max_range=8.0)
            grid = g.frozen()
        scan = frame(rng, 5.0, 999)
        pose = np.array([[10.0, 0.0, math.pi / 2]])

        def update():
            g = grid.copy()
            integrate_frame(g, scan, pose, geometry, params, max_range=8.0)
            g.frozen()

        hits, free = grid.hits, grid.free
        dense = best(lambda: (hits.copy(), free.copy()), args.repeat)
        tiled = best(update, args.repeat)

        def read_occupied():
            g = grid.copy()
            getattr(g, "_dense", {}).clear()     # (assembled anew, as for each new map)
            g.occupied()

        occupied = best(read_occupied, args.repeat)
        cells = grid.shape[0] * grid.shape[1]
        rooms = building_grid(side, resolution)
        plan_s = best(lambda: plan_on_grid(rooms, np.zeros((0, 2)), (1.0, 1.0),
                                           (side - 2.0, side - 2.0, 0.0),
                                           robot_radius=0.37, margin=0.3), 1)
        print(f"{name}: {cells / 1e6:.1f} x 10^6 cells, {grid.layers} band layers\n"
              f"  frame (copy + integrate + freeze) {1e3 * tiled:8.2f} ms   "
              f"dense copy alone {1e3 * dense:8.2f} ms   ratio {dense / tiled:6.1f}x\n"
              f"  occupied (the planner's read)     {1e3 * occupied:8.2f} ms", flush=True)
        if tile:
            tile_bytes = (sum(t.nbytes for t in grid.hit_tiles.values())
                          + sum(t.nbytes for t in grid.free_tiles.values()))
            print(f"  memory after 20 m: tiles {tile_bytes / 1e6:7.1f} MB "
                  f"({grid.tiles_in_use()} tiles), dense "
                  f"{(hits.nbytes + free.nbytes) / 1e6:7.1f} MB")
        print(f"  plan corner to corner across {side:.0f} m x {side:.0f} m of rooms "
              f"({rooms.shape[0] * rooms.shape[1] / 1e6:.1f} x 10^6 cells): {plan_s:6.2f} s",
              flush=True)
        if goal_field is not None:
            # the rooms as a known map (the planner's static layer), 40 people sensed in them
            goal = (side - 2.0, side - 2.0, 0.0)
            start = time.perf_counter()
            field = goal_field(rooms, goal, robot_radius=0.37, margin=0.3)
            field_s = time.perf_counter() - start
            people = rng.uniform(1.0, side - 1.0, (40, 2))
            kw = dict(robot_radius=0.37, margin=0.3)
            plain_s = best(lambda: plan_on_grid(rooms, people, (1.0, 1.0), goal, **kw), 1)
            guided_s = best(lambda: plan_on_grid(rooms, people, (1.0, 1.0), goal, field=field,
                                                 **kw), 1)
            print(f"  the same with 40 people sensed: {plain_s:6.2f} s; bounded by the rooms' "
                  f"cost to the goal {guided_s:6.2f} s ({plain_s / guided_s:.1f}x; the bound "
                  f"made once, {field_s:.2f} s)", flush=True)


if __name__ == "__main__":
    main()
