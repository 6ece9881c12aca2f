"""The tilting laser scanner system: what its beams meet."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from mssr_drake.messages import LaserScan
from mssr_drake.scenario import LaserScannerParams
from mssr_drake.systems.station.scanner import TiltingLaserScanner
from mssr_drake.world import load_robot_geometry, load_world


def _scan_once(world_sdf, pose, params, t=0.5):
    world = load_world(world_sdf)
    scanner = TiltingLaserScanner(world=world, geometry=load_robot_geometry(), params=params)
    context = scanner.CreateDefaultContext()
    scanner.get_base_pose_input_port().FixValue(context, pose)
    simulator = Simulator(scanner, context)
    simulator.AdvanceTo(t)
    return scanner.GetOutputPort("scan").Eval(context), scanner


def test_eq1_a_down_pitched_beam_meets_the_floor(tmp_path):
    f = tmp_path / "floor.sdf"
    f.write_text('<?xml version="1.0"?><sdf version="1.9"><world name="w"><model name="floor">'
                 '<static>true</static><link name="floor"><collision name="floor"><pose>0 0 -0.05 '
                 '0 0 0</pose><geometry><box><size>40 40 0.1</size></box></geometry></collision>'
                 '</link></model></world></sdf>')
    params = LaserScannerParams(mode="fixed", fixed_pitch_deg=-5.0, range_bias_bound=0.0)
    scan, _ = _scan_once(f, [0.0, 0.0, 0.0], params)
    geometry = load_robot_geometry()
    _, p_BL = geometry.laser_pose_in_base(math.radians(-5))
    h = p_BL[0, 2]
    ahead = np.argmin(np.abs(scan.angles - math.pi / 2))
    # Eq. 1: y = h / tan α, i.e. a range of h / sin α along the beam.
    assert scan.ranges[ahead] == pytest.approx(h / math.sin(math.radians(5)), abs=6e-4)
    assert h == pytest.approx(0.40, abs=0.005)


def test_a_wall_ahead_and_its_reflector():
    params = LaserScannerParams(mode="fixed", fixed_pitch_deg=0.0)
    scan, scanner = _scan_once("models/worlds/lab.sdf", [4.0, 4.5, 0.0], params)
    assert isinstance(scan, LaserScan) and scan.words.size == 101
    ahead = np.argmin(np.abs(scan.angles - math.pi / 2))
    # The inner wall's face at x = 5.95 and its reflector post (r = 4 cm) at x = 6.15.
    laser_x = 4.0 + load_robot_geometry().p_BP[0] + load_robot_geometry().p_PL[0]
    assert scan.ranges[ahead] == pytest.approx(5.95 - laser_x, abs=2e-3)


def test_non_finite_pose_is_refused():
    with pytest.raises(ValueError, match="base_pose is not finite"):
        _scan_once("models/worlds/arch_corridor.sdf", [np.nan, 0.0, 0.0],
                   LaserScannerParams(mode="fixed"))
