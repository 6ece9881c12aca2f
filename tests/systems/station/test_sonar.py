"""The sonar ring's math: what a cone of rays ranges."""

import math

import numpy as np
import pytest

from mssr_drake.raycast import HALFSPACE
from mssr_drake.scenario import SonarParams
from mssr_drake.systems.station.sonar_math import cone_directions, obstacles_for_sonar, sonar_range
from primitives import box, primitives


def test_sonar_ranges_a_wall_ahead_and_misses_an_oblique_one():
    params = SonarParams(noise_std=0.0)
    wall = primitives(box([2.0, 0.0, 1.0], [0.05, 3.0, 1.0]))
    d = cone_directions(params)
    r = sonar_range(wall, np.array([0.0, 0.0, 0.22]), d, params, np.ones(len(d)))
    assert r == pytest.approx(1.95, abs=0.011)
    # The same wall turned 70°: every ray meets it past the critical incidence.
    oblique = primitives(box([2.0, 0.0, 1.0], [0.05, 3.0, 1.0], yaw=math.radians(70)))
    d0 = cone_directions(SonarParams(cone_half_angle_deg=5.0, rays_azimuth=3))
    p5 = SonarParams(cone_half_angle_deg=5.0, rays_azimuth=3, noise_std=0.0)
    assert math.isnan(sonar_range(oblique, np.zeros(3) + [0, 0, 0.22], d0, p5, np.ones(len(d0))))
    lucky = sonar_range(oblique, np.zeros(3) + [0, 0, 0.22], d0, p5, np.zeros(len(d0)))
    assert math.isfinite(lucky)      # an echo by chance (uniform < oblique_echo_probability)


def test_sonar_does_not_range_the_ground():
    ground = primitives((HALFSPACE, np.eye(3), np.zeros(3), np.zeros(3)),
                    box([0, 0, -0.05], [10, 10, 0.05]), box([3, 0, 0.5], [0.1, 0.1, 0.5]))
    seen = obstacles_for_sonar(ground)
    assert len(seen) == 1 and seen.p_WG[0, 0] == 3


def test_the_ring_fires_its_rangers_in_turn_and_ranges_a_wall_ahead(robot_geometry):
    """A wall 1.95 m ahead of the base's centre: each ranging period one ranger, in the
    robot's order; the front one ranges it from its own place (0.25 m ahead), the side
    ones see nothing (no uniform draws, no noise: the rays' own echoes only)."""
    import types

    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from mssr_drake.systems.station.sonar import SonarRing

    params = SonarParams(noise_std=0.0)
    world = types.SimpleNamespace(primitives=primitives(box([2.0, 0.0, 1.0], [0.05, 3.0, 1.0])))
    builder = DiagramBuilder()
    ring = builder.AddSystem(SonarRing(world=world, sonars=robot_geometry.sonars, params=params))
    pose = builder.AddSystem(ConstantVectorSource([0.0, 0.0, 0.0]))
    builder.Connect(pose.get_output_port(), ring.GetInputPort("base_pose"))
    simulator = Simulator(builder.Build())
    context = ring.GetMyContextFromRoot(simulator.get_context())
    names, n = ring.names, len(ring.names)
    simulator.AdvanceTo(1.5 * params.ranging_period)       # (the update at its period done)
    times = ring.GetOutputPort("times").Eval(context)
    assert times[0] == pytest.approx(params.ranging_period) and np.isnan(times[1:]).all()
    simulator.AdvanceTo((n + 0.5) * params.ranging_period)
    ranges = ring.GetOutputPort("ranges").Eval(context)
    times = ring.GetOutputPort("times").Eval(context)
    np.testing.assert_allclose(times, params.ranging_period * np.arange(1, n + 1))
    front = names.index("sonar_front")
    assert ranges[front] == pytest.approx(1.95 - robot_geometry.sonars["sonar_front"][0][0],
                                          abs=0.011)
    for side in ("sonar_left", "sonar_right"):
        assert np.isnan(ranges[names.index(side)]), side
