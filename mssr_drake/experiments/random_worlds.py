"""Random corridors for the navigation Monte Carlo study, and their true shortest paths.

:func:`random_corridor` draws a corridor with boxes, tables and arches placed
between the start and the goal, as an SDF text; :func:`true_shortest_path`
rasterises the true geometry (every primitive that reaches into the robot's
height, whatever the map's band) and plans on it with the same planner, so a
sample knows whether a path exists at all and how long the shortest one is.
"""

import math

import numpy as np

from mssr_drake.messages import OccupancyGrid
from mssr_drake.systems.navigation.planner_math import plan_on_grid
from mssr_drake.world import World

#: The corridor: x ∈ [−W/2, W/2], y ∈ [−1.5, L − 1.5]; start (0, 0, 90°), goal (0, L − 3, 90°).
WIDTH, LENGTH = 6.0, 12.0
START = (0.0, 0.0, 90.0)
GOAL = (0.0, LENGTH - 3.0, 90.0)


def _box(name, x, y, z, sx, sy, sz, yaw=0.0, rgba="0.6 0.6 0.6 1"):
    pose = f"{x:.4f} {y:.4f} {z:.4f} 0 0 {yaw:.4f}"
    geometry = f"<geometry><box><size>{sx:.4f} {sy:.4f} {sz:.4f}</size></box></geometry>"
    return (f'<collision name="{name}"><pose>{pose}</pose>{geometry}</collision>'
            f'<visual name="{name}"><pose>{pose}</pose>{geometry}'
            f'<material><diffuse>{rgba}</diffuse></material></visual>')


def random_corridor(rng: np.random.Generator, *, obstacles: tuple[int, int] = (2, 4)) -> str:
    """An SDF world: the corridor's floor and walls, and 2–4 boxes, tables or arches in
    y ∈ [2, L − 5], none on another (rejection sampling)."""
    y0, y1 = -1.5, LENGTH - 1.5
    parts = [_box("floor", 0, (y0 + y1) / 2, -0.05, WIDTH, LENGTH, 0.1, rgba="0.5 0.45 0.4 1")]
    walls = [_box("south", 0, y0, 1.0, WIDTH, 0.1, 2.0), _box("north", 0, y1, 1.0, WIDTH, 0.1, 2.0),
             _box("west", -WIDTH / 2, (y0 + y1) / 2, 1.0, 0.1, LENGTH, 2.0),
             _box("east", WIDTH / 2, (y0 + y1) / 2, 1.0, 0.1, LENGTH, 2.0)]
    placed, models = [], []
    count = int(rng.integers(obstacles[0], obstacles[1] + 1))
    for k in range(200):
        if len(models) == count:
            break
        kind = rng.choice(["box", "table", "arch"])
        x, y = rng.uniform(-WIDTH / 2 + 0.8, WIDTH / 2 - 0.8), rng.uniform(2.0, LENGTH - 5.0)
        yaw = float(rng.uniform(-math.pi, math.pi)) if kind == "box" else 0.0
        if kind == "box":
            sx, sy, h = rng.uniform(0.3, 0.9), rng.uniform(0.3, 0.9), rng.uniform(0.3, 1.5)
            radius = math.hypot(sx, sy) / 2
            body = [_box("box", 0, 0, h / 2, sx, sy, h, yaw, "0.55 0.35 0.15 1")]
        elif kind == "table":           # its top in the 0.8–1.2 m band, the robot not under it
            sx, sy, top = rng.uniform(0.8, 1.6), rng.uniform(0.6, 1.0), rng.uniform(0.85, 1.0)
            radius = math.hypot(sx, sy) / 2
            body = [_box("top", 0, 0, top - 0.02, sx, sy, 0.04, 0, "0.7 0.5 0.3 1")]
            for i, (a, b) in enumerate([(1, 1), (1, -1), (-1, 1), (-1, -1)]):
                body.append(_box(f"leg{i}", a * (sx / 2 - 0.04), b * (sy / 2 - 0.04),
                                 (top - 0.04) / 2, 0.05, 0.05, top - 0.04, 0, "0.3 0.3 0.3 1"))
        else:                            # an arch lower than the robot, like fig. 13's gate
            span, bar = rng.uniform(1.0, 1.8), rng.uniform(0.85, 1.0)
            radius = span / 2 + 0.1
            body = [_box("left_post", -span / 2, 0, (bar + 0.15) / 2, 0.1, 0.1, bar + 0.15),
                    _box("right_post", span / 2, 0, (bar + 0.15) / 2, 0.1, 0.1, bar + 0.15),
                    _box("crossbar", 0, 0, bar + 0.075, span + 0.1, 0.1, 0.15)]
        if any(math.hypot(x - px, y - py) < radius + pr + 0.2 for px, py, pr in placed):
            continue
        placed.append((x, y, radius))
        models.append(f'<model name="{kind}{len(models)}"><static>true</static>'
                      f'<pose>{x:.4f} {y:.4f} 0 0 0 0</pose><link name="link">'
                      + "".join(body) + "</link></model>")
    return ('<?xml version="1.0"?>\n<sdf version="1.9"><world name="random_corridor">'
            '<model name="floor"><static>true</static><link name="link">' + parts[0]
            + '</link></model><model name="walls"><static>true</static><link name="link">'
            + "".join(walls) + "</link></model>" + "".join(models) + "</world></sdf>")


def true_obstacle_grid(world: World, grid: OccupancyGrid, robot_height: float) -> np.ndarray:
    """The cells of ``grid`` whose centre lies in the plan view of a primitive whose height
    interval meets [2 cm, ``robot_height``] (:func:`~mssr_drake.world.obstacle_cells`)."""
    from mssr_drake.world import obstacle_cells

    return obstacle_cells(world, *grid.cell_centres(), robot_height)


def true_shortest_path(world: World, grid: OccupancyGrid, start_xy, goal_pose, *,
                       robot_radius: float, robot_height: float, occupied=None):
    """The planner's path on the true geometry (its length, or None: no path exists);
    ``occupied``: :func:`true_obstacle_grid`'s cells, if already made."""
    truth = grid.copy()
    if occupied is None:
        occupied = true_obstacle_grid(world, grid, robot_height)
    truth.set_counts(hits=np.where(occupied, truth.hit_threshold, 0))
    plan = plan_on_grid(truth, np.zeros((0, 2)), start_xy, goal_pose, robot_radius=robot_radius,
                        margin=0.0, clear_start_radius=robot_radius)
    return None if plan is None else plan.length
