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


@pytest.mark.parametrize("beams", [181, 81 * 181])    # (one frame; a sweep: on every core)
def test_the_beams_world_rays_are_the_optical_frame_turned_onto_the_base(beams):
    """The compiled rays (each beam at its own pitch and base pose) are those of the optical
    frame's pose (:meth:`laser_pose_in_base`, 3 × 3 matrices) turned onto the base's
    heading and carried to its position: the beam at LMS angle a leaves the optical centre
    along sin(a)·x_L − cos(a)·y_L."""
    geometry = load_robot_geometry()
    rng = np.random.default_rng(3)
    angles = rng.uniform(0.0, math.pi, beams)
    pitch = rng.uniform(-0.4, 0.4, beams)
    poses = np.column_stack([rng.uniform(-5, 5, beams), rng.uniform(-5, 5, beams),
                             rng.uniform(-math.pi, math.pi, beams)])
    origins, directions = geometry.laser_rays_W_stacked(poses, pitch, angles)
    R_BL, p_BL = geometry.laser_pose_in_base(pitch)
    d_L = np.column_stack([np.sin(angles), -np.cos(angles), np.zeros(beams)])
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    R_WB = np.zeros((beams, 3, 3))
    R_WB[:, 0, 0], R_WB[:, 0, 1], R_WB[:, 1, 0], R_WB[:, 1, 1], R_WB[:, 2, 2] = c, -s, s, c, 1.0
    want_d = np.einsum("nij,nj->ni", R_WB, np.einsum("nij,nj->ni", R_BL, d_L))
    want_o = np.einsum("nij,nj->ni", R_WB, p_BL) + np.column_stack([poses[:, :2],
                                                                     np.zeros(beams)])
    assert np.allclose(directions, want_d, atol=1e-14) and np.allclose(origins, want_o,
                                                                        atol=1e-14)
    assert np.allclose(np.linalg.norm(directions, axis=1), 1.0, atol=1e-14)
    # the component tuples are the same rays, broadcast as asked (one pose for every beam)
    (ox, oy, oz), (dx, dy, dz) = geometry.laser_rays_W(poses[0], pitch[None, :], angles)
    assert ox.shape == (1, beams)
    one, _ = geometry.laser_rays_W_stacked(np.broadcast_to(poses[0], (beams, 3)), pitch,
                                           angles)
    assert np.array_equal(np.stack([ox[0], oy[0], oz[0]], axis=-1), one)


@pytest.mark.parametrize("frames", [1, 81])           # (one frame; a sweep: on every core)
def test_the_laser_cast_in_one_pass_is_the_rays_then_the_cast(frames):
    """:meth:`cast_laser` (the rays made and walked in one compiled pass) gives what making
    the rays and casting them apart gives, to the bit: for a robot that stands still (one
    pose broadcast, the mount's trigonometry reused) and for one that moves (a pose per
    beam), with the angles along any axis."""
    from mssr_drake.raycast import Primitives, cast_rays

    geometry = load_robot_geometry()
    world = load_world("models/worlds/lab.sdf")
    rng = np.random.default_rng(5)
    angles = np.radians(np.arange(0.0, 181.0))
    pitch = rng.uniform(-0.1, 0.5, (frames, angles.size))
    moving = np.array([1.0, 1.0, 0.5]) + rng.normal(0.0, 0.3, (frames, angles.size, 3))
    for poses, pitch_, angles_ in [
            (np.broadcast_to([1.0, 1.0, 0.5], (frames, angles.size, 3)), pitch, angles[None]),
            (moving, pitch, angles),
            (moving, np.full_like(pitch, 0.2), angles),               # (a mount held level)
            (moving[..., None, :], pitch[..., None], angles[:, None])]:  # (angles not last)
        ranges, hit, origins, directions = geometry.cast_laser(world.primitives, poses, pitch_,
                                                               angles_, 16.0)
        o, d = geometry.laser_rays_W_stacked(poses, pitch_, angles_)
        r, h = cast_rays(world.primitives, o.reshape(-1, 3), d.reshape(-1, 3), max_range=16.0)
        assert ranges.shape == hit.shape == o.shape[:-1] and origins.shape == o.shape
        np.testing.assert_array_equal(origins, o)
        np.testing.assert_array_equal(directions, d)
        np.testing.assert_array_equal(ranges.reshape(-1), r)
        np.testing.assert_array_equal(hit.reshape(-1), h)
        assert 0.5 < np.isfinite(r).mean()
    # the rays of beams whose angles vary along another axis than the last are each its own
    R_BL, _ = geometry.laser_pose_in_base(np.full(3, 0.2))
    _, d = geometry.laser_rays_W_stacked(np.zeros(3), 0.2, angles[:3, None])
    want = np.einsum("nij,nj->ni", R_BL, np.column_stack([np.sin(angles[:3]),
                                                           -np.cos(angles[:3]), np.zeros(3)]))
    np.testing.assert_allclose(d[:, 0], want, atol=1e-14)
    # a world whose arrays are frozen: the same machine code, the same results
    frozen = [np.array(a) for a in (world.primitives.kind, world.primitives.R_WG,
                                    world.primitives.p_WG, world.primitives.half)]
    for a in frozen:
        a.flags.writeable = False
    again = geometry.cast_laser(Primitives(*frozen), moving, pitch, angles, 16.0)
    np.testing.assert_array_equal(again[0], geometry.cast_laser(world.primitives, moving, pitch,
                                                                angles, 16.0)[0])
    # no beams at all: nothing, of the shapes asked for
    ranges, hit, origins, _ = geometry.cast_laser(world.primitives, moving[:, :0], pitch[:, :0],
                                                  angles[:0], 16.0)
    assert ranges.shape == hit.shape == (frames, 0) and origins.shape == (frames, 0, 3)
    # a world with nothing in it: the rays, no hits
    empty = Primitives(np.zeros(0), np.zeros((0, 3, 3)), np.zeros((0, 3)), np.zeros((0, 3)))
    ranges, hit, origins, _ = geometry.cast_laser(empty, moving, pitch, angles, 16.0)
    assert np.all(np.isinf(ranges)) and np.all(hit == -1)
    np.testing.assert_array_equal(origins, geometry.laser_rays_W_stacked(moving, pitch,
                                                                         angles)[0])


def test_the_robot_is_parsed_once_per_file_version_and_each_caller_gets_its_own_copy(tmp_path):
    from mssr_drake.resources import ROBOT_SDF
    from mssr_drake.world import _ROBOTS

    robot = tmp_path / "robot.sdf"
    robot.write_text(ROBOT_SDF.read_text())
    first = load_robot_geometry(robot)
    assert len([k for k in _ROBOTS if k[0] == str(robot.resolve())]) == 1
    first.p_BP[:] = 99.0                                 # (a caller's own copy)
    first.sonars.clear()
    second = load_robot_geometry(robot)
    assert second is not first and second.sonars and np.all(second.p_BP < 99.0)
    np.testing.assert_array_equal(second.p_BP, load_robot_geometry(ROBOT_SDF).p_BP)
    # a changed file (its size: a write in the same clock tick keeps the time) is parsed
    # again: the mirror's centre 10 cm further ahead of the pivot
    old = '<frame name="laser_optical" attached_to="laser_mount"><pose>0.03 0 0 0 0 0</pose>'
    assert old in robot.read_text()
    robot.write_text(robot.read_text().replace(old, old.replace("0.03 0 0", "0.130 0 0")))
    assert load_robot_geometry(robot).p_PL[0] == pytest.approx(second.p_PL[0] + 0.1)
