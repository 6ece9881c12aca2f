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
