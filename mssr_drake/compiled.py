"""The compiled (Numba) kernels the navigation diagram calls in its loop, loaded before it.

Numba compiles a kernel on its first call (or loads it from its cache, ``cache=True``: tens of
milliseconds each, and the first kernel of a process loads Numba's own registries): a
real-time loop would lose periods to it, a Monte Carlo worker a part of its first sample.
:func:`warm_up` calls each with tiny inputs of the very types the diagram passes, so that
they are ready (the hardware run calls it before its loop; the studies' fork server before
it forks the workers, which inherit them).
"""


def warm_up() -> None:
    """Loads (or, on a fresh install, compiles) the compiled kernels the navigation diagram
    calls in its loop — the EKF's step, the planner's search and its memory of points, the
    potential field's scene flow, the arbiter's free distances and turn guard, the laser's
    rays, the ray caster's grid walk (the simulated sensors) — with
    tiny inputs of the very types it passes: the first call of each, in a period, took tens of
    milliseconds (Numba loading its cache), two or three periods lost at the start. (The map
    localizer's kernels load when its field is made, before the loop.)"""
    import numpy as np

    from mssr_drake.messages import OccupancyGrid
    from mssr_drake.raycast import BOX, Primitives, cast_rays
    from mssr_drake.systems.navigation import (
        ekf_math,
        planner_math,
        potential_field_math,
        safety_math,
    )
    from mssr_drake.systems.station import people_math
    from mssr_drake.world import RobotGeometry

    def frozen(a):
        a = np.array(a)
        a.flags.writeable = False   # (the states' arrays are frozen: Numba's other signature)
        return a

    x = np.zeros(ekf_math.STATE_SIZE)
    for x, P in ((x, np.eye(len(x))), (x, frozen(np.eye(len(x)))), (frozen(x), np.eye(len(x))),
                 (frozen(x), frozen(np.eye(len(x))))):
        ekf_math.predict(x, P, 1.0, 1.0, 0.02, R=0.1, L=0.4, delta=0.01)
        _, A, Q = ekf_math.process_model(x, 1.0, 1.0, 0.02, R=0.1, L=0.4, delta=0.01)
        ekf_math.propagate(P, A, Q)
        ekf_math.predict_terms(x, P, 1.0, 1.0, 0.02, R=0.1, L=0.4, delta=0.01)
        ekf_math.lag_predict(np.zeros((2, 2, len(x), len(x))), A, Q)
        ekf_math.lag_predict(frozen(np.zeros((2, 2, len(x), len(x)))), A, Q)
    z_pred, H = ekf_math.heading(x)
    ekf_math.gated_update(x, np.eye(len(x)), [0.0], z_pred, H, np.eye(1), [0], 1.0)
    grid = OccupancyGrid.empty((0.0, 0.0), 0.1, 2.0, 2.0)
    for expect_blocked in (False, True):        # (True: the reachability flood first)
        plan = planner_math.plan_on_grid(grid, np.array([[1.0, 1.5]]), (0.5, 0.5),
                                         (1.5, 1.5, 0.0), robot_radius=0.2, margin=0.05,
                                         expect_blocked=expect_blocked)
    if plan is not None:
        planner_math.path_free_on_grid(grid, plan.points, robot_radius=0.2)
    walls = np.zeros((20, 20), bool)
    walls[::2] = True                           # (many walls: the distance transform's way)
    planner_math.grown(walls, [4.0])
    for new in (np.ones((2, 2)), frozen(np.ones((2, 2)))):
        planner_math.merge_points(np.zeros((1, 3)), new, 1.0, 0.05)
        for path in (np.zeros((2, 2)), frozen(np.zeros((2, 2)))):   # (the field's path check)
            planner_math.distances_to_path(path, new)
    geometry = RobotGeometry(R_BP=np.eye(3), p_BP=np.zeros(3), R_PL=np.eye(3), p_PL=np.zeros(3),
                             height=1.0, footprint_radius=0.3)
    # (the laser's rays, a frame's, made and cast: not a sweep's, whose kernels run on every
    # core — the studies' fork server warms up, and a process that forks after its threads
    # have run under GNU OpenMP is killed)
    geometry.laser_rays_W_stacked(np.zeros(3), np.zeros(1), np.zeros(1))
    prims = Primitives([BOX], [np.eye(3)], [[2.0, 0.0, 0.0]], [[0.5, 0.5, 0.5]])
    geometry.cast_laser(prims, np.zeros(3), np.zeros(1), np.zeros(1), 1.0)
    for rays in ([[1.0, 0.0, 0.0]], [[1.0, 0.0, 0.0]] * 2):   # (one origin for one ray or all)
        cast_rays(prims, [[0.0, 0.0, 0.0]], rays)   # (the world's grid walk)
    xy = np.array([[0.0, 0.0], [1.0, 0.0]])
    for then in (xy, frozen(xy)):       # (the field's scene flow: an earlier, frozen frame)
        potential_field_math.nearest_two(xy, then)
        potential_field_math.rigid_motion(xy, then, np.zeros(2), np.ones(2, bool), 1.0)
        # (the arbiter's geometry: the field's frozen points, the map's cells)
        safety_math.free_distances((0.0, 0.0, 0.0), then, half_width=0.2, front=0.3,
                                   curvature=1.0)
        safety_math.turn_sweeps_into((0.0, 0.0, 0.0), then, 0.1, 1.0, 0.5, front=0.3,
                                     rear=-0.3, half_width=0.2, margin=0.01)
    potential_field_math._common_turn(np.ones(2), np.zeros(2))
    people_math.social_force(xy, xy, xy, xy[:1], xy[:1], [0.1])
    people_math.keep_clear_of(xy, xy, (0.5, 0.5), 0.5, 0.05, [1.0, 1.0])
    rays = np.array([[1.0, 0.0, 0.0]])
    people_math.cast_people([0.0, 0.0, 1.0], rays, xy, 0.25, 1.7)
    people_math.cast_people([[0.0, 0.0, 1.0]], rays, xy[None], 0.25, 1.7)
