"""The laser landmark detector's math: reflector returns clustered into posts."""

import math

import numpy as np
import pytest

from mssr_drake.systems.navigation.landmarks_math import cluster_reflector_returns


def _post_frame(centre, radius=0.04, far=9.0, angles=np.radians(np.arange(0, 181.0))):
    """A level LMS frame of a post at ``centre`` (x ahead, y left of the LRF): each beam
    meets the circle or the wall ``far`` behind; reflector bits on the post's returns."""
    directions = np.stack([np.sin(angles), -np.cos(angles)], axis=1)
    along = directions @ centre
    off2 = centre @ centre - along ** 2
    hit = (off2 < radius ** 2) & (along > 0)
    ranges = np.where(hit, along - np.sqrt(np.maximum(radius ** 2 - off2, 0.0)), far)
    return angles, ranges, hit.astype(np.uint8) * 7


def test_reflector_clusters():
    angles, ranges, reflector = _post_frame(np.array([3.0, 0.0]))
    _, ranges_left, reflector_left = _post_frame(
        2.0 * np.array([math.cos(math.radians(60.3)), math.sin(math.radians(60.3))]))
    ranges = np.where(reflector_left > 0, ranges_left, ranges)
    reflector = np.maximum(reflector, reflector_left)
    values, times, _ = cluster_reflector_returns(ranges, angles, reflector, np.zeros(181),
                                                 gap=0.15, landmark_radius=0.04,
                                                 beam_times=np.arange(181.0))
    assert values.shape == (2, 2)
    # within the post's ambiguity (where the beam grid meets it), well under the raw mean
    # return's 3.2 cm
    np.testing.assert_allclose(values[:, 0], [3.0, 2.0], atol=0.01)
    np.testing.assert_allclose(values[:, 1], [0.0, math.radians(60.3)], atol=math.radians(0.3))
    np.testing.assert_allclose(times, [90.0, 150.5])


def test_reflector_centres_are_unbiased_where_two_beams_meet_a_post():
    """At 3–4 m one or two beams of 1° meet a 4 cm post: the centre a·π/4 behind the mean
    return was 2–2.4 mm short there on average; the beam pattern's centre is not, and the
    standard deviations it gives are its errors'."""
    rng = np.random.default_rng(3)
    for r in (2.0, 3.5, 6.0):
        errors, stds = [], []
        for psi in rng.uniform(-0.8, 0.8, 600):
            angles, ranges, reflector = _post_frame(r * np.array([math.cos(psi), math.sin(psi)]))
            values, _, std = cluster_reflector_returns(ranges, angles, reflector, np.zeros(181),
                                                       gap=0.15, landmark_radius=0.04)
            if not len(values):
                continue                      # (at 6 m the post may fall between beams)
            errors.append((values[0, 0] - r, math.remainder(values[0, 1] - psi, 2 * math.pi)))
            stds.append(std[0])
        errors, stds = np.array(errors), np.array(stds)
        # (within a fifth: the range's σ, under 1.5 mm where it is low by that much, beside
        # the LMS's 5 mm noise)
        normalised = np.sqrt(np.mean((errors / stds) ** 2, axis=0))
        assert 0.9 < normalised[0] < 1.25 and 0.9 < normalised[1] < 1.1, (r, normalised)
        standard_error = errors[:, 0].std() / math.sqrt(len(errors))   # 0.2–0.4 mm
        assert abs(errors[:, 0].mean()) < 3 * standard_error, r
        assert abs(errors[:, 1].mean()) < math.radians(0.03), r
        assert errors[:, 0].std() < 0.0095, r                # at most 0.223 a (one beam)


def test_a_post_partly_hidden_or_at_the_frames_edge_is_no_landmark():
    angles, ranges, reflector = _post_frame(np.array([0.3, 2.5]))    # beams 82–84 (about)
    hit = np.flatnonzero(reflector)
    values, _, _ = cluster_reflector_returns(ranges, angles, reflector, np.zeros(181), gap=0.15,
                                          landmark_radius=0.04)
    assert len(values) == 1
    ranges[hit[-1] + 1] = 1.5            # something nearer right beside it
    values, _, _ = cluster_reflector_returns(ranges, angles, reflector, np.zeros(181), gap=0.15,
                                          landmark_radius=0.04)
    assert len(values) == 0
    edge = np.zeros(181, np.uint8)
    edge[:2] = 7                         # a run that begins the frame
    values, _, _ = cluster_reflector_returns(np.full(181, 3.0), angles, edge, np.zeros(181),
                                          gap=0.15, landmark_radius=0.04)
    assert len(values) == 0


def test_reflector_clusters_of_a_tilted_scanner():
    """With the mount pitched, each return is placed along its own 3D ray."""
    from mssr_drake.world import load_robot_geometry

    g = load_robot_geometry()
    pitch = math.radians(25)
    angles = np.radians(np.arange(0, 181.0))
    # A post 3 m straight ahead of the laser's level point: the 90° beam meets it after
    # 3 / cos(pitch) (its surface), a little off because the optical centre tilts too.
    o, d = g.laser_rays_in_base(pitch, math.pi / 2)
    ref = g.laser_offset_xy()
    r_beam = (ref[0] + 3.0 - 0.04 - o[0]) / d[0]
    ranges = np.full(181, np.nan)
    reflector = np.zeros(181)
    ranges[90], reflector[90] = r_beam, 7
    values, _, _ = cluster_reflector_returns(ranges, angles, reflector, np.full(181, pitch),
                                          gap=0.15, landmark_radius=0.04, geometry=g,
                                          reference=ref)
    # One beam, and its neighbours (1.1° away in azimuth, the fan tilted) saw nothing: the
    # post's centre is within 0.34° of this one, so about a behind the return (3.0 m; the
    # a·π/4 of a beam anywhere across the post would say 2.991 m).
    assert values[0, 0] == pytest.approx(3.0, abs=2e-3)
    assert values[0, 1] == pytest.approx(0.0, abs=1e-12)


def test_the_detector_reads_each_new_frame_once(robot_geometry):
    """The LaserLandmarkDetector alone, a frame of a post 3 m ahead fed to it: one landmark
    (r, ψ) measured, with the frame's number and time; the same frame again is no new
    reading."""
    from pydrake.systems.analysis import Simulator

    from mssr_drake.messages import LaserScan
    from mssr_drake.scenario import LaserLandmarkParams
    from mssr_drake.systems.navigation.landmarks import LaserLandmarkDetector

    angles, ranges, reflector = _post_frame(np.array([3.0, 0.0]))
    scan = LaserScan(frame=4, time=0.25, sweep_frame=False, angles=angles,
                     beam_times=np.full(181, 0.25), pitch=np.zeros(181),
                     words=np.round(ranges * 1000).astype(np.uint16), ranges=ranges,
                     reflector=reflector)
    detector = LaserLandmarkDetector(params=LaserLandmarkParams(), period=0.1)
    context = detector.CreateDefaultContext()
    landmarks = detector.GetOutputPort("landmarks")
    assert landmarks.Eval(context).seq == -1
    detector.GetInputPort("scan").FixValue(context, scan)
    simulator = Simulator(detector, context)
    simulator.AdvanceTo(0.05)
    m = landmarks.Eval(context)
    assert m.seq == 0 and m.source_frame == 4 and m.time == 0.25
    assert m.values.shape == (1, 2) and m.ids.tolist() == [-1]
    np.testing.assert_allclose(m.values[0], [3.0, 0.0], atol=0.01)
    simulator.AdvanceTo(0.35)
    assert landmarks.Eval(context).seq == 0                  # the same frame: not again
