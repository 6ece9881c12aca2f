"""The map localizer system alone: frames of a room and the EKF's prior fixed on its inputs,
frame after frame. (Its math: test_localization_math.py; in the loop: test_localization.py.)"""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from mssr_drake.messages import LaserScan
from mssr_drake.scenario import LocalizationParams
from mssr_drake.systems.navigation import localization_math as lm
from mssr_drake.systems.navigation.ekf import EkfState
from mssr_drake.systems.navigation.localization import TRACKING, MapLocalizer

RES = 0.05


def _room():
    """A 6 m × 4 m room's walls, one cell thick, and a pillar off centre: (occupied, free,
    origin)."""
    occ = np.zeros((100, 140), bool)                  # 5 m × 7 m from (-0.5, -0.5)
    occ[10, 10:130] = occ[89, 10:130] = True
    occ[10:90, 10] = occ[10:90, 129] = True
    occ[46:50, 46:51] = True                          # the pillar
    free = np.zeros_like(occ)
    free[11:89, 11:129] = True
    return occ, free & ~occ, np.array([-0.5, -0.5])


def _frame(occ, origin, pose, geometry, frame, t):
    """The level LMS frame (181 beams) at ``pose``, cast on the grid in 5 mm steps."""
    angles = np.radians(np.arange(0.0, 181.0))
    (ox, oy, _), (dx, dy, _) = geometry.laser_rays_in_base(np.zeros(181), angles)
    c, s = math.cos(pose[2]), math.sin(pose[2])
    x0, y0 = pose[0] + c * ox - s * oy, pose[1] + s * ox + c * oy
    ux, uy = c * dx - s * dy, s * dx + c * dy
    steps = np.arange(0.0, 8.0, 0.005)
    cols = ((x0[:, None] + steps * ux[:, None] - origin[0]) / RES).astype(int)
    rows = ((y0[:, None] + steps * uy[:, None] - origin[1]) / RES).astype(int)
    hit = occ[np.clip(rows, 0, occ.shape[0] - 1), np.clip(cols, 0, occ.shape[1] - 1)]
    ranges = np.where(hit.any(axis=1), steps[hit.argmax(axis=1)], np.nan)
    return LaserScan(frame=frame, time=t, angles=angles, beam_times=np.full(181, t),
                     pitch=np.zeros(181), words=np.round(np.nan_to_num(ranges) * 1000)
                     .astype(np.uint16), ranges=ranges, reflector=np.zeros(181, np.uint8))


def test_told_where_it_starts_the_localizer_matches_each_frame_at_the_true_pose(
        robot_geometry):
    occ, free, origin = _room()
    field = lm.likelihood_field(occ, free, origin, RES, sigma=0.05, z_hit=0.95, z_rand=0.05,
                                max_range=8.0)
    localizer = MapLocalizer(field=field, params=LocalizationParams(), geometry=robot_geometry,
                             period=0.1, offset=0.05, max_range=8.0, range_noise_std=0.01)
    context = localizer.CreateDefaultContext()
    match = localizer.GetOutputPort("map_match")
    assert match.Eval(context).seq == -1
    truth = np.array([4.0, 1.5, 0.3])
    prior = truth + [0.04, -0.03, math.radians(1.0)]       # the EKF a little off
    simulator = Simulator(localizer, context)
    for k in range(30):                                    # 3 s of frames, the robot at rest
        t = 0.1 * k
        localizer.GetInputPort("scan").FixValue(
            context, _frame(occ, origin, truth, robot_geometry, k, t))
        localizer.GetInputPort("ekf_state").FixValue(context, EkfState(
            x=np.array([*prior, 0.0, 0.0, 0.0, 0.0]), P=np.diag([0.01, 0.01, 0.003, 1e-4,
                                                                 1e-4, 1e-4, 1e-6]),
            time_valid=t, odometry=prior.copy()))
        simulator.AdvanceTo(t + 0.1)
    m = match.Eval(context)
    status = localizer.GetOutputPort("localization_status").Eval(context)
    assert status[0] == TRACKING and m.seq >= 0 and m.source_frame >= 20
    np.testing.assert_allclose(m.pose[:2], truth[:2], atol=0.02)
    assert m.pose[2] == pytest.approx(truth[2], abs=math.radians(0.5))
    assert m.score > 0.8 and np.all(np.linalg.eigvalsh(m.covariance) > 0)


def _tracking_room(robot_geometry, **params):
    occ, free, origin = _room()
    field = lm.likelihood_field(occ, free, origin, RES, sigma=0.05, z_hit=0.95, z_rand=0.05,
                                max_range=8.0)
    localizer = MapLocalizer(field=field, params=LocalizationParams(**params),
                             geometry=robot_geometry, period=0.1, offset=0.05, max_range=8.0,
                             range_noise_std=0.01)
    return occ, origin, localizer


def test_matches_refused_while_the_frames_fit_at_the_estimate_do_not_make_it_lost(
        robot_geometry):
    """People standing where the map has a jamb pull the matches off (seed 906654279 of the
    localization study among 8 people: 45 cm, with a 1 cm σ) and the EKF's gate refuses them;
    the frames still fit the map at the estimate: the estimate is not lost (it was, and the
    search took 31 s). Where they do not fit there, it is."""
    from mssr_drake.systems.navigation.ekf import CorrectionCounts

    occ, origin, localizer = _tracking_room(robot_geometry)
    truth = np.array([4.0, 1.5, 0.3])
    # (20 cm off: the match fits, at the truth, and the estimate does not — lost by the
    # refusals; 60 cm off, the window misses the truth: lost by the frames' fit)
    for prior, losses in ((truth, 0), (truth + [0.0, 0.2, 0.0], 1),
                          (truth + [0.0, 0.6, 0.0], 1)):
        context = localizer.CreateDefaultContext()
        simulator = Simulator(localizer, context)
        for k in range(30):                                # 3 s of frames, each refused
            t = 0.1 * k
            localizer.GetInputPort("scan").FixValue(
                context, _frame(occ, origin, truth, robot_geometry, k, t))
            counts = {"map_match": CorrectionCounts(accepted=0, rejected=k)}
            localizer.GetInputPort("ekf_state").FixValue(context, EkfState(
                x=np.array([*prior, 0.0, 0.0, 0.0, 0.0]),
                P=np.diag([1e-4, 1e-4, 1e-4, 1e-4, 1e-4, 1e-4, 1e-6]), time_valid=t,
                odometry=prior.copy(), counts=counts))
            simulator.AdvanceTo(t + 0.1)
        state = localizer.GetOutputPort("localizer_state").Eval(context)
        assert state.losses == losses, prior
        assert (state.mode == TRACKING) == (losses == 0)


def test_a_drift_is_one_correction_frame_after_frame_people_pull_it_about(robot_geometry):
    """The estimate is set to a refused match (a local reset) only where the last frames'
    corrections agree: a drift. The seed's matches, pulled by people, did not."""
    from mssr_drake.systems.navigation.localization import LocalizerState

    _, _, localizer = _tracking_room(robot_geometry)
    s = LocalizerState()
    drift = [(0.0, -0.080 - 0.002 * k, 0.001) for k in range(4)]
    s.corrections = tuple(drift)
    assert localizer._one_correction(s)
    s.corrections = tuple(drift[:3])                       # too few yet
    assert not localizer._one_correction(s)
    s.corrections = ((0.003, -0.440, 0.0), (0.012, -0.480, 0.0), (-0.005, -0.314, 0.0),
                     (-0.003, -0.122, 0.0))
    assert not localizer._one_correction(s)


def test_a_robot_standing_among_people_who_block_its_beams_is_not_lost(robot_geometry):
    """People crowding round a robot that stands and waits (the bench's building route among
    8 people: 70 % of the beams and more stopped short, no rescue) make its frames stop
    fitting; its wheels have not moved: it is not lost (it was, and searched the map for
    minutes from the pose it had). The same frames while the estimate moves: lost."""
    occ, origin, localizer = _tracking_room(robot_geometry)
    rng = np.random.default_rng(3)
    for step, losses in ((0.0, 0), (0.03, 1)):
        context = localizer.CreateDefaultContext()
        simulator = Simulator(localizer, context)
        pose = np.array([3.0, 1.5, 0.3])
        for k in range(50):
            t = 0.1 * k
            if k >= 10:                                    # people close in; it moves on or not
                pose = pose + [step * math.cos(0.3), step * math.sin(0.3), 0.0]
            scan = _frame(occ, origin, pose, robot_geometry, k, t)
            if k >= 10:
                crowd = rng.random(181) < 0.85             # beams stopped 0.4–0.6 m off
                ranges = np.where(crowd, rng.uniform(0.4, 0.6, 181), scan.ranges)
                scan = LaserScan(frame=k, time=t, angles=scan.angles, beam_times=scan.beam_times,
                                 pitch=scan.pitch, words=np.round(np.nan_to_num(ranges) * 1000)
                                 .astype(np.uint16), ranges=ranges, reflector=scan.reflector)
            localizer.GetInputPort("scan").FixValue(context, scan)
            localizer.GetInputPort("ekf_state").FixValue(context, EkfState(
                x=np.array([*pose, 0.0, 0.0, 0.0, 0.0]),
                P=np.diag([1e-4, 1e-4, 1e-4, 1e-4, 1e-4, 1e-4, 1e-6]), time_valid=t,
                odometry=pose.copy()))
            simulator.AdvanceTo(t + 0.1)
        state = localizer.GetOutputPort("localizer_state").Eval(context)
        assert state.losses == losses, step
        assert (state.mode == TRACKING) == (losses == 0)
