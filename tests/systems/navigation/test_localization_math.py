"""The localizer's math: the distance transform, the likelihood field, the scan matcher (window,
refinement, covariance, branch and bound) and the particle filter's parts."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mssr_drake.map_world import sample_floor_plan
from mssr_drake.systems.navigation import localization_math as lm
from mssr_drake.systems.navigation import particle_filter_math as pf

RES = 0.05


def _brute_squared_distance(mask):
    ii, jj = np.nonzero(mask)
    ny, nx = mask.shape
    gi, gj = np.mgrid[0:ny, 0:nx]
    if not len(ii):
        return np.full(mask.shape, 1e20)
    d = (gi[..., None] - ii) ** 2 + (gj[..., None] - jj) ** 2
    return d.min(axis=-1).astype(float)


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 14), st.integers(1, 14), st.integers(0, 2**31 - 1),
       st.floats(0.0, 0.6))
def test_the_distance_transform_is_exact(ny, nx, seed, density):
    mask = np.random.default_rng(seed).random((ny, nx)) < density
    np.testing.assert_array_equal(lm.squared_distance_transform(mask),
                                  _brute_squared_distance(mask))


def _room(width=6.0, height=4.0, margin=0.5):
    """A room's map: walls one cell thick round width × height [m], a pillar in it."""
    nx, ny = int((width + 2 * margin) / RES), int((height + 2 * margin) / RES)
    occ = np.zeros((ny, nx), bool)
    m = int(margin / RES)
    occ[m, m:nx - m] = occ[ny - m - 1, m:nx - m] = True
    occ[m:ny - m, m] = occ[m:ny - m, nx - m - 1] = True
    occ[ny // 2 - 4:ny // 2, nx // 3:nx // 3 + 5] = True        # a pillar, off centre
    free = np.zeros_like(occ)
    free[m + 1:ny - m - 1, m + 1:nx - m - 1] = True
    free &= ~occ
    return occ, free, np.array([-margin, -margin])


def _field(occ, free, origin, sigma=0.05):
    return lm.likelihood_field(occ, free, origin, RES, sigma=sigma, z_hit=0.95, z_rand=0.05,
                               max_range=8.0)


def cast_on_grid(occ, origin, pose, angles, *, max_range=8.0, step=0.001):
    """Ranges of 2D beams from ``pose`` to the first occupied cell (marching at 1 mm)."""
    x, y, th = pose
    r = np.arange(0.0, max_range, step)
    out = np.full(len(angles), np.nan)
    for k, a in enumerate(angles):
        j = np.floor((x + r * math.cos(th + a) - origin[0]) / RES).astype(int)
        i = np.floor((y + r * math.sin(th + a) - origin[1]) / RES).astype(int)
        ok = (i >= 0) & (i < occ.shape[0]) & (j >= 0) & (j < occ.shape[1])
        hit = np.zeros(len(r), bool)
        hit[ok] = occ[i[ok], j[ok]]
        first = np.flatnonzero(hit)
        if len(first):
            out[k] = r[first[0]]
    return out


def scan_points(ranges, angles):
    keep = np.isfinite(ranges)
    a, r = angles[keep], ranges[keep]
    return (np.column_stack([r * np.cos(a), r * np.sin(a)]),
            np.column_stack([np.cos(a), np.sin(a)]))


ANGLES = np.radians(np.arange(-90.0, 90.5, 1.0))


def test_the_signed_distance_is_zero_on_a_wall_face_and_metric_off_it():
    occ, free, origin = _room()
    field = _field(occ, free, origin)
    # the south wall's cells are row 10 (y from 0 to 0.05): its north face at y = 0.05
    xs = np.linspace(0.5, 2.5, 9)
    for y, expected in ((0.05, 0.0), (0.15, 0.10), (0.40, 0.35)):
        d = field.distance_at(np.column_stack([xs, np.full(9, y)]))
        np.testing.assert_allclose(d, expected, atol=1e-9)
    assert np.all(field.distance_at([[1.0, 0.025]]) < 0)              # inside the wall


def test_the_refinement_finds_the_true_pose_and_the_range_bias_moves_it_by_its_sensitivity():
    occ, free, origin = _room()
    field = _field(occ, free, origin)
    truth = np.array([1.3, 1.1, 0.4])
    ranges = cast_on_grid(occ, origin, truth, ANGLES)
    points, directions = scan_points(ranges, ANGLES)
    start = truth + [0.04, -0.03, math.radians(1.5)]
    fit = lm.refine(field, points, directions, start)
    assert np.hypot(*(fit.pose[:2] - truth[:2])) < 0.004
    assert abs(fit.pose[2] - truth[2]) < math.radians(0.1)
    assert fit.inliers == fit.points == len(points)
    # the same scan with every range 1 cm long: the pose moves by S · b, to first order
    b = 0.01
    long = lm.refine(field, *scan_points(ranges + b, ANGLES), fit.pose)
    np.testing.assert_allclose(long.pose - fit.pose, fit.bias_sensitivity * b, atol=1.5e-3)


def test_the_residuals_variance_is_the_noises_with_the_range_bias_fitted_out():
    """A range bias spreads the residuals by itself (a room's far walls cannot all move out
    by b), but the filter takes it through the sensitivity: the match's variance is the
    noise's. And a narrower σ refines as well, its inliers still counted within 2σ_hit."""
    occ, free, origin = _room()
    field = _field(occ, free, origin)
    truth = np.array([1.3, 1.1, 0.4])
    ranges = cast_on_grid(occ, origin, truth, ANGLES)
    noise = np.random.default_rng(3).normal(0.0, 0.005, len(ranges))
    for b in (0.0, 0.02, -0.03):
        points, directions = scan_points(ranges + noise + b, ANGLES)
        fit = lm.refine(field, points, directions, truth)
        # (the residuals' plain variance at the fit, the bias in it)
        c, s = math.cos(fit.pose[2]), math.sin(fit.pose[2])
        world = fit.pose[:2] + points @ np.array([[c, s], [-s, c]])
        plain = float(np.mean(field.distance_at(world) ** 2))
        assert 0.004 < math.sqrt(fit.residual_variance) < 0.006, b
        if b:
            assert plain > 2.0 * fit.residual_variance, b
        narrow = lm.refine(field, points, directions, truth, sigma=0.02)
        assert np.hypot(*(narrow.pose[:2] - fit.pose[:2])) < 0.002
        assert narrow.inliers == fit.inliers


def test_the_window_match_and_its_covariance_say_a_corridor_is_uncertain_along_its_axis():
    # a long corridor along x, 2 m wide, no end in sight of the scan
    nx, ny = int(40 / RES), int(3 / RES)
    occ = np.zeros((ny, nx), bool)
    occ[int(0.5 / RES), :] = occ[int(2.5 / RES), :] = True
    free = np.zeros_like(occ)
    free[int(0.5 / RES) + 1:int(2.5 / RES), :] = True
    origin = np.array([-20.0, -1.5])
    field = _field(occ, free, origin)
    truth = np.array([0.0, 0.0, 0.05])
    angles = np.radians(np.arange(-90.0, 90.5, 1.0))
    ranges = cast_on_grid(occ, origin, truth, angles, max_range=6.0)
    points, directions = scan_points(ranges, angles)
    prior = truth + [0.1, 0.06, math.radians(2.0)]
    surface = lm.match_window(field, points, prior, half_width=0.4, half_angle=math.radians(5))
    best, _ = surface.best()
    assert abs(best[1] - truth[1]) <= RES and abs(best[2] - truth[2]) < math.radians(1)
    fit = lm.refine(field, points, directions, best)
    _, surface_cov = lm.surface_covariance(surface, 4.0)
    cov = lm.match_covariance(fit, surface_cov, correlation=4.0, noise_floor=0.005)
    assert abs(fit.pose[1] - truth[1]) < 0.005
    sx, sy = math.sqrt(cov[0, 0]), math.sqrt(cov[1, 1])
    assert sx > 0.1 and sy < 0.01 and sx > 20 * sy      # along the axis: the window's spread


def test_a_room_match_is_certain_in_every_direction():
    occ, free, origin = _room()
    field = _field(occ, free, origin)
    truth = np.array([2.6, 2.0, -0.3])
    points, directions = scan_points(cast_on_grid(occ, origin, truth, ANGLES), ANGLES)
    surface = lm.match_window(field, points, truth + [-0.05, 0.05, 0.02], half_width=0.2,
                              half_angle=math.radians(4))
    fit = lm.refine(field, points, directions, surface.best()[0])
    cov = lm.match_covariance(fit, lm.surface_covariance(surface, 4.0)[1], correlation=4.0,
                              noise_floor=0.005)
    assert np.all(np.sqrt(np.diag(cov)[:2]) < 0.01) and math.sqrt(cov[2, 2]) < math.radians(0.5)


def test_branch_and_bound_finds_the_best_cell_pose_of_a_brute_force_search():
    rng = np.random.default_rng(5)
    occ = rng.random((40, 50)) < 0.08
    field = _field(occ, ~occ, np.zeros(2))
    points = rng.uniform(-0.8, 0.8, (25, 2))
    step = math.radians(20.0)
    found = lm.match_global(lm.GlobalSearch(field, levels=3), points, theta_step=step)
    # brute force: every cell centre, every heading of the same grid
    n_theta = int(math.ceil(2 * math.pi / step))
    best = -math.inf
    for k in range(n_theta):
        th = k * 2 * math.pi / n_theta
        c, s = math.cos(th), math.sin(th)
        q = points @ np.array([[c, s], [-s, c]])
        for i in range(40):
            for j in range(50):
                x, y = (j + 0.5) * RES, (i + 0.5) * RES
                cj = np.floor((q[:, 0] + x) / RES).astype(int)
                ci = np.floor((q[:, 1] + y) / RES).astype(int)
                inside = (ci >= 0) & (ci < 40) & (cj >= 0) & (cj < 50)
                score = field.score[ci[inside], cj[inside]].sum() + field.low * (~inside).sum()
                best = max(best, score)
    assert found.score == pytest.approx(best, abs=1e-3)
    assert found.second_score <= found.score


def test_the_global_match_finds_the_robot_in_a_building_and_its_second_mode_is_far_worse():
    image = sample_floor_plan(12.0, 16.0, RES, rng=np.random.default_rng(2), speckle=0)
    occ, free = image[::-1] == 0, image[::-1] == 254
    origin = np.array([-6.5, -8.5])
    field = _field(occ, free, origin)
    truth = np.array([-3.4, -4.0, 2.0])
    angles = np.radians(np.arange(0.0, 360.0, 2.0))     # a turn in place's frames
    points, _ = scan_points(cast_on_grid(occ, origin, truth, angles, max_range=6.0), angles)
    found = lm.match_global(lm.GlobalSearch(field), points)
    assert np.hypot(*(found.pose[:2] - truth[:2])) < 2 * RES
    assert abs(math.remainder(found.pose[2] - truth[2], 2 * math.pi)) < math.radians(2)
    assert found.score - found.second_score > 50.0


def test_better_elsewhere_finds_the_place_a_wrong_start_hides_and_nothing_at_the_right_one():
    image = sample_floor_plan(12.0, 16.0, RES, rng=np.random.default_rng(2), speckle=0)
    occ, free = image[::-1] == 0, image[::-1] == 254
    origin = np.array([-6.5, -8.5])
    field = _field(occ, free, origin)
    search = lm.GlobalSearch(field)
    truth = np.array([-3.4, -4.0, 2.0])
    angles = np.radians(np.arange(0.0, 360.0, 2.0))
    points, _ = scan_points(cast_on_grid(occ, origin, truth, angles, max_range=6.0), angles)
    margin = 4.0 * math.log(1000.0)

    def told_score(pose):
        return lm.match_window(field, points, pose, half_width=0.3,
                               half_angle=math.radians(10.0)).best()[1]

    assert lm.better_elsewhere(search, points, truth, min_score=told_score(truth) + margin) \
        is None
    wrong = truth + np.array([3.0, 1.5, 0.0])            # the map's frame off by metres
    found = lm.better_elsewhere(search, points, wrong, min_score=told_score(wrong) + margin)
    assert found is not None
    assert np.hypot(*(found[0][:2] - truth[:2])) < 2 * RES
    # the exclusion is the pose told's neighbourhood: a start told 40° off is found out too
    turned = truth + np.array([0.0, 0.0, math.radians(40.0)])
    assert lm.better_elsewhere(search, points, turned,
                               min_score=told_score(turned) + margin) is not None


def test_frame_points_keep_the_returns_in_the_band_and_take_out_the_motion():
    from mssr_drake.messages import LaserScan
    from mssr_drake.world import load_robot_geometry

    geometry = load_robot_geometry()
    angles = np.radians([60.0, 90.0, 120.0])
    scan = LaserScan(frame=0, time=1.0, angles=angles, beam_times=np.array([0.99, 0.995, 1.0]),
                     pitch=np.radians([10.0, 10.0, 10.0]), ranges=np.array([3.0, 20.0, 0.05]))
    still = np.zeros((3, 3))
    points, directions, index = lm.frame_points(scan, still, geometry, band=(0.1, 2.0))
    assert index.tolist() == [0]             # beyond the range, and too near, are dropped
    (ox, oy, oz), (dx, dy, dz) = geometry.laser_rays_in_base(scan.pitch, angles)
    np.testing.assert_allclose(points[0], [ox[0] + 3 * dx[0], oy[0] + 3 * dy[0]])
    moved = np.array([[0.1, 0.0, 0.0], [0.05, 0.0, 0.0], [0.0, 0.0, 0.0]])
    shifted, _, _ = lm.frame_points(scan, moved, geometry, band=(0.1, 2.0))
    np.testing.assert_allclose(shifted[0] - points[0], [0.1, 0.0])
    assert lm.frame_points(scan, still, geometry, band=(1.5, 2.0))[2].size == 0


# ---------------------------------------------------------------------------
# The particle filter


def test_kld_sample_count_is_foxs_bound():
    # n = (k-1)/(2ε) (1 - 2/(9(k-1)) + sqrt(2/(9(k-1))) z)^3 (AMCL's pf_resample_limit)
    for k, eps, z in ((2, 0.05, 3.0), (10, 0.05, 3.0), (500, 0.01, 2.33)):
        b = 2 / (9 * (k - 1))
        expected = math.ceil((k - 1) / (2 * eps) * (1 - b + math.sqrt(b) * z) ** 3)
        assert pf.kld_sample_count(k, eps, z) == expected
    assert pf.kld_sample_count(1, 0.05, 3.0) == 1
    ks = np.arange(0, 3000)
    np.testing.assert_array_equal(pf.kld_sample_counts(ks, 0.05, 3.0),
                                  [pf.kld_sample_count(int(k), 0.05, 3.0) for k in ks])


def test_the_weights_are_the_same_in_the_tiles_order_and_packed():
    rng = np.random.default_rng(3)
    table = rng.uniform(-8, 0, (60, 80))
    normals = rng.normal(size=(60, 80, 2))
    particles = np.column_stack([rng.uniform(-1, 5, 500), rng.uniform(-1, 4, 500),
                                 rng.uniform(-math.pi, math.pi, 500)])
    points, rays = rng.uniform(-1, 1, (30, 2)), lm.unit_rays(rng.normal(size=(30, 2)))
    args = (particles, points, table, (0.0, 0.0), 0.05, -9.0)
    got = pf.log_weights(*args, rays=rays, normals=normals)
    packed = pf.log_weights(*args, rays=rays, packed=pf.pack_field(table, normals))
    # one at a time (no reordering), against the float32 table the packing holds
    one = np.array([pf.log_weights(particles[k:k + 1], points, table, (0.0, 0.0), 0.05, -9.0,
                                   rays=rays, normals=normals)[0] for k in range(500)])
    np.testing.assert_allclose(got, one, rtol=0, atol=1e-12)
    np.testing.assert_allclose(packed, got, rtol=0, atol=1e-12)
    assert np.ptp(got) > 1.0


def test_low_variance_resampling_keeps_each_particle_in_proportion_to_its_weight():
    rng = np.random.default_rng(0)
    w = np.array([0.5, 0.25, 0.125, 0.125])
    counts = np.bincount(pf.low_variance_resample(w, 800, rng), minlength=4)
    np.testing.assert_array_equal(counts, [400, 200, 100, 100])     # systematic: exact


def test_kld_resampling_keeps_few_particles_for_one_mode_and_many_for_a_spread():
    rng = np.random.default_rng(1)
    tight = np.column_stack([rng.normal(0, 0.05, 5000), rng.normal(0, 0.05, 5000),
                             rng.normal(0, 0.02, 5000)])
    spread = np.column_stack([rng.uniform(0, 30, 5000), rng.uniform(0, 30, 5000),
                              rng.uniform(-math.pi, math.pi, 5000)])
    w = np.full(5000, 1 / 5000)
    few = pf.kld_resample(tight, w, rng, min_particles=100, max_particles=5000,
                          epsilon=0.05, z=3.0)
    many = pf.kld_resample(spread, w, rng, min_particles=100, max_particles=5000,
                           epsilon=0.05, z=3.0)
    assert 100 <= len(few) < 300 and len(many) == 5000


def test_clusters_find_two_modes_and_average_the_heading_across_pi():
    rng = np.random.default_rng(3)
    a = np.column_stack([rng.normal(2, 0.05, 600), rng.normal(1, 0.05, 600),
                         np.pi + rng.normal(0, 0.05, 600)])
    a[:, 2] = np.arctan2(np.sin(a[:, 2]), np.cos(a[:, 2]))          # either side of ±π
    b = np.column_stack([rng.normal(-5, 0.05, 400), rng.normal(3, 0.05, 400),
                         rng.normal(0.5, 0.05, 400)])
    found = pf.clusters(np.vstack([a, b]), np.full(1000, 1e-3))
    assert len(found) == 2
    assert found[0].weight == pytest.approx(0.6) and found[1].weight == pytest.approx(0.4)
    assert abs(math.remainder(found[0].mean[2] - math.pi, 2 * math.pi)) < 0.02
    assert math.sqrt(found[0].covariance[2, 2]) < 0.08               # not ~π: wrapped


def test_the_motion_model_moves_the_particles_by_the_odometry_on_average():
    rng = np.random.default_rng(4)
    start = np.tile([1.0, 2.0, math.pi / 2], (20000, 1))
    moved = pf.motion_update(start, (0.5, 0.0, 0.2), (0.2, 0.2, 0.2, 0.2), rng)
    # rot1 = 0 with variance α₂ trans² (0.05): the mean of cos is exp(−σ²/2)
    np.testing.assert_allclose(moved[:, 0].mean(), 1.0, atol=0.01)
    np.testing.assert_allclose(moved[:, 1].mean(), 2.0 + 0.5 * math.exp(-0.05 / 2), atol=0.005)
    np.testing.assert_allclose(moved[:, 2].mean(), math.pi / 2 + 0.2, atol=0.01)
    assert 0.05 < moved[:, 1].std() < 0.5
    still = pf.motion_update(start, (0.0, 0.0, 0.0), (0.2, 0.2, 0.2, 0.2), rng)
    np.testing.assert_array_equal(still, start)                       # no motion, no noise


def test_free_space_poses_lie_in_free_cells():
    occ, free, origin = _room()
    poses = pf.sample_free_poses(free, origin, RES, 2000, np.random.default_rng(6))
    j = np.floor((poses[:, 0] - origin[0]) / RES).astype(int)
    i = np.floor((poses[:, 1] - origin[1]) / RES).astype(int)
    assert free[i, j].all()
    assert np.ptp(poses[:, 2]) > 6.0


def test_a_direction_left_unconstrained_carries_no_range_bias_sensitivity():
    # a corridor along x: the covariance leaves x free; the sensitivity's x part goes
    cov = np.diag([lm.UNCONSTRAINED, 1e-6, 1e-8])
    np.testing.assert_allclose(lm.measured_only([40.0, 0.3, 0.1], cov), [0.0, 0.3, 0.1])
    assert lm.constrained(np.diag([0.01, 0.01, 1e-4]), position=0.15, heading=0.02)
    assert not lm.constrained(cov, position=0.15, heading=0.02)
    turned = np.array([[0.5, 0.49, 0], [0.49, 0.5, 0], [0, 0, 1e-5]]) * 0.1   # long diagonally
    assert not lm.constrained(turned, position=0.15, heading=0.02)


def test_a_return_on_a_walls_far_face_does_not_fit():
    # a wall 0.15 m thick along x; the robot above it looks down at it: its returns lie on the
    # upper face. The same points a wall's thickness lower lie on the lower face, which the
    # beams would have had to cross: without the beams' directions both fit alike; with them,
    # only the near face does.
    nx, ny = 80, 60
    occ = np.zeros((ny, nx), bool)
    occ[20:23, :] = True                                     # y from 1.0 to 1.15 m
    field = _field(occ, ~occ, np.zeros(2))
    truth = np.array([2.0, 2.0, -math.pi / 2])               # facing the wall
    angles = np.radians(np.arange(-40.0, 40.5, 2.0))
    ranges = cast_on_grid(occ, np.zeros(2), truth, angles, max_range=4.0)
    points, rays = scan_points(ranges, angles)
    lower = truth + [0.0, -0.15, 0.0]
    blind = [lm.match_window(field, points, pose, half_width=0.0, half_angle=0.0).best()[1]
             for pose in (truth, lower)]
    seen = [lm.match_window(field, points, pose, half_width=0.0, half_angle=0.0,
                            rays=rays).best()[1] for pose in (truth, lower)]
    assert blind[0] == pytest.approx(blind[1], abs=1.0)
    assert seen[0] == pytest.approx(blind[0]) and seen[1] < seen[0] - 20 * len(points) / 10
    far = lm.refine(field, points, rays, lower, iterations=0)
    near = lm.refine(field, points, rays, truth, iterations=0)
    assert far.inliers == 0 and near.inliers == len(points)


def test_a_pose_elsewhere_along_the_flat_direction_is_no_second_mode():
    # a corridor along x: the scan fits as well 0.2 m on along it, nowhere else
    thetas = np.radians([-1.0, 0.0, 1.0])
    scores = np.full((3, 11, 11), -50.0)
    scores[1, 5, 5] = 0.0
    scores[1, 5, 9] = -0.1                               # (x + 0.2 m, same y and θ)
    surface = lm.WindowSurface(prior=np.zeros(3), thetas=thetas, step=0.05, half=(5, 5),
                               scores=scores)
    far = dict(exclude=0.125, exclude_angle=math.radians(2.5))
    assert lm.second_mode(surface, 1.0, **far) > 0.4
    flat = lm.unconstrained_directions(np.diag([lm.UNCONSTRAINED, 1e-6, 1e-6]))
    np.testing.assert_allclose(np.abs(flat[:, 0]), [1, 0, 0])
    assert lm.second_mode(surface, 1.0, flat=flat, **far) < 1e-6
    scores[1, 8, 5] = -0.1                               # across it too: a second mode
    assert lm.second_mode(surface, 1.0, flat=flat, **far) > 0.2


def test_a_second_mode_leaves_only_its_own_direction_unmeasured():
    # the scan fits as well 0.15 m across (y) as at the best pose: the match cannot tell the
    # two apart along y, and still measures x and θ, where they agree
    thetas = np.radians([-1.0, 0.0, 1.0])
    scores = np.full((3, 11, 11), -50.0)
    scores[1, 5, 5] = 0.0
    scores[1, 8, 5] = -0.1                               # (y + 0.15 m)
    surface = lm.WindowSurface(prior=np.zeros(3), thetas=thetas, step=0.05, half=(5, 5),
                               scores=scores)
    far = dict(exclude=0.125, exclude_angle=math.radians(2.5))
    found = lm.ambiguous_directions(surface, 1.0, **far)
    assert found.shape == (3, 1)
    np.testing.assert_allclose(np.abs(found[:, 0]), [0, 1, 0], atol=1e-9)
    # one that lies along a corridor's axis (flat already) is none
    scores[1, 8, 5] = -50.0
    scores[1, 5, 9] = -0.1
    flat = lm.unconstrained_directions(np.diag([lm.UNCONSTRAINED, 1e-6, 1e-6]))
    assert lm.ambiguous_directions(surface, 1.0, flat=flat, **far).shape == (3, 0)
    # two modes in different directions: both are left unmeasured, θ still measured
    scores[1, 8, 5] = -0.1
    found = lm.ambiguous_directions(surface, 1.0, **far)
    assert found.shape == (3, 2)
    np.testing.assert_allclose(found.T @ found, np.eye(2), atol=1e-9)
    np.testing.assert_allclose(found[2], 0.0, atol=1e-9)
    # a clear single peak: nothing ambiguous
    scores[1, 8, 5] = scores[1, 5, 9] = -50.0
    assert lm.ambiguous_directions(surface, 1.0, **far).shape == (3, 0)


def test_a_flat_direction_is_the_surfaces_not_the_fits_eigenvector():
    # a corridor along y whose fit couples y a little with the heading (a door far along it):
    # the window fits as well along y to its edges. An error of 1 m along the axis must not
    # show in what the match says it measures (it leaked through the fit's tilted eigenvector)
    information = np.array([[4e2, 0.0, 0.0],
                            [0.0, 1e-3, 1.0],
                            [0.0, 1.0, 3e3]])
    fit = lm.Refined(pose=np.zeros(3), information=information, residual_variance=1e-4,
                     bias_sensitivity=np.zeros(3), cost=0.0, inliers=100, points=100,
                     iterations=3)
    half = 0.5
    surface_cov = np.diag([2e-4, half ** 2 / 3, 1e-6])       # spread along y, to the edges
    cov = lm.match_covariance(fit, surface_cov, correlation=1.0, noise_floor=0.005,
                              window=(half, half, math.radians(5)))
    flat = lm.unconstrained_directions(cov)
    assert flat.shape == (3, 1) and abs(flat[1, 0]) > 0.999999
    along_axis = np.array([0.0, 1.0, 0.0])
    info = np.linalg.inv(cov)
    assert along_axis @ info @ along_axis < 1e-3             # (it was 3: 1.8 σ a metre)
    # the heading and x are still measured as the fit says
    assert math.sqrt(cov[2, 2]) < 1e-3 and math.sqrt(cov[0, 0]) < 1e-2


def test_a_person_in_front_of_a_wall_is_a_short_return_and_a_return_through_one_is_not():
    """The room's walls cast from (4.5, 1): the returns on them are not short; the same beams
    stopped halfway (people in front of the walls) are; returns placed 1 m beyond the walls
    (a pose that is wrong: their beams cross a wall) are not."""
    occ, free, origin = _room()
    field = _field(occ, free, origin)
    pose = np.array([4.5, 1.0, 0.3])
    ranges = cast_on_grid(occ, origin, pose, ANGLES)
    points, rays = scan_points(ranges, ANGLES)
    sensor = (0.0, 0.0)
    assert not lm.short_returns(field, points, rays, pose, sensor).any()
    halfway, rays_h = scan_points(0.5 * ranges, ANGLES)
    short = lm.short_returns(field, halfway, rays_h, pose, sensor)
    # (but those that stop near the pillar, within 2σ of its face)
    near_pillar = field.distance_at(halfway @ np.array([[math.cos(0.3), math.sin(0.3)],
                                                        [-math.sin(0.3), math.cos(0.3)]])
                                    + pose[:2]) <= 2 * field.sigma
    assert short[~near_pillar].all() and short.mean() > 0.9
    beyond, rays_b = scan_points(ranges + 1.0, ANGLES)
    assert not lm.short_returns(field, beyond, rays_b, pose, sensor).any()
    # with the sensor 0.2 m ahead of the base, the points' own beams from there
    ahead = np.array([0.2, 0.0])
    short = lm.short_returns(field, halfway + ahead, rays_h, pose, ahead)
    assert short[~near_pillar].all()
