"""The studies' samples: the random start and goal pairs of a world."""

import numpy as np

from mssr_drake.scenario import load_scenario


def test_random_pairs_lie_in_free_space_with_a_path_between():
    """navigation --world: each pair at least PAIR_DISTANCE apart, the robot clear of every
    obstacle at both (room to turn in place), a path between on the true geometry, the
    same pair for the same seed."""
    from mssr_drake.experiments.navigation import fit_map_to_world
    from mssr_drake.experiments.studies import PAIR_DISTANCE, random_pair
    from mssr_drake.systems.navigation.builder import initial_grid
    from mssr_drake.world import (
        ClearanceChecker,
        load_robot_geometry,
        load_world,
        resolve_world_path,
    )

    scenario = load_scenario(scenario_name="montecarlo_navigation", scenario_text=["world: lab"])
    fit_map_to_world(scenario)
    world, geometry = load_world(resolve_world_path("lab")), load_robot_geometry()
    checker = ClearanceChecker(resolve_world_path("lab"))
    grid = initial_grid(scenario)
    radius = geometry.footprint_radius + scenario.navigation.inflation_margin
    pairs = [random_pair(world, grid, np.random.default_rng(seed), robot_radius=radius,
                         robot_height=geometry.height) for seed in range(4)]
    again = random_pair(world, grid, np.random.default_rng(0), robot_radius=radius,
                        robot_height=geometry.height)
    np.testing.assert_array_equal(again[0], pairs[0][0])
    for start, goal, shortest in pairs:
        assert np.hypot(*(goal[:2] - start[:2])) >= PAIR_DISTANCE
        assert shortest >= np.hypot(*(goal[:2] - start[:2])) - 0.1
        for pose in (start, goal):
            for heading in np.radians(np.arange(0, 360, 30)):
                assert checker.clearance([pose[0], pose[1], heading])[0] > 0
