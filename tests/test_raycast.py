import math

import numpy as np
import pytest

from mssr_drake.raycast import (
    BOX,
    CYLINDER,
    HALFSPACE,
    SPHERE,
    Primitives,
    cast_fans,
    cast_rays,
    fan_directions,
    intersect_pairs,
    surface_normal,
    surface_normals,
)
from mssr_drake.world import WorldError, load_world
from primitives import box, primitives


def _rz(yaw):
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _one(kind, R, p, half):
    return Primitives([kind], [R], [p], [half])


@pytest.mark.parametrize("prims, origin, direction, expected", [
    (_one(BOX, np.eye(3), [5, 0, 0], [1, 1, 1]), [0, 0, 0], [1, 0, 0], 4.0),
    (_one(BOX, _rz(math.pi / 4), [5, 0, 0], [1, 1, 1]), [0, 0, 0], [1, 0, 0], 5 - math.sqrt(2)),
    (_one(BOX, np.eye(3), [5, 0, 0], [1, 1, 1]), [0, 0, 2.5], [1, 0, 0], math.inf),
    (_one(CYLINDER, np.eye(3), [3, 0, 0], [0.5, 0.5, 1]), [0, 0, 0], [1, 0, 0], 2.5),
    (_one(CYLINDER, np.eye(3), [3, 0, 0], [0.5, 0.5, 1]), [3, 0, 5], [0, 0, -1], 4.0),
    (_one(CYLINDER, _ry(math.pi / 2), [5, 0, 0], [0.5, 0.5, 1]), [0, 0, 0], [1, 0, 0], 4.0),
    (_one(CYLINDER, np.eye(3), [3, 0.3, 0], [0.5, 0.5, 1]), [0, 0, 0], [1, 0, 0], 3 - 0.4),
    (_one(SPHERE, np.eye(3), [0, 0, 5], [1, 1, 1]), [0, 0, 0], [0, 0, 1], 4.0),
    (_one(SPHERE, np.eye(3), [0, 1.01, 5], [1, 1, 1]), [0, 0, 0], [0, 0, 1], math.inf),
    (_one(HALFSPACE, np.eye(3), [0, 0, 0], [0, 0, 0]), [0, 0, 1],
     [1 / math.sqrt(2), 0, -1 / math.sqrt(2)], math.sqrt(2)),
    (_one(HALFSPACE, np.eye(3), [0, 0, 0], [0, 0, 0]), [0, 0, 1], [1, 0, 0], math.inf),
])
@pytest.mark.parametrize("dense", [False, True])
def test_analytic_ranges(prims, origin, direction, expected, dense):
    r, hit = cast_rays(prims, [origin], [direction], dense=dense)
    assert r[0] == pytest.approx(expected, rel=1e-12)
    assert hit[0] == (0 if math.isfinite(expected) else -1)


@pytest.mark.parametrize("dense", [False, True])
def test_nearest_of_several_and_max_range(dense):
    prims = Primitives([BOX, SPHERE], [np.eye(3)] * 2, [[6, 0, 0], [3, 0, 0]],
                       [[1, 1, 1], [0.5] * 3])
    r, hit = cast_rays(prims, [[0, 0, 0]] * 2, [[1, 0, 0], [-1, 0, 0]], dense=dense)
    assert r[0] == pytest.approx(2.5) and hit[0] == 1
    assert np.isinf(r[1]) and hit[1] == -1
    r, hit = cast_rays(prims, [[0, 0, 0]], [[1, 0, 0]], max_range=2.0, dense=dense)
    assert np.isinf(r[0]) and hit[0] == -1


def _random_world(rng, n=40):
    kind = rng.integers(0, 3, n)
    kind[0] = HALFSPACE
    yaw = rng.uniform(-3, 3, n)
    tilt = rng.uniform(-0.4, 0.4, n)
    R = np.array([_rz(y) @ _ry(t) for y, t in zip(yaw, tilt)])
    R[0] = np.eye(3)
    p = np.column_stack([rng.uniform(-7, 7, n), rng.uniform(-7, 7, n), rng.uniform(0, 2, n)])
    p[0] = 0
    half = rng.uniform(0.1, 0.8, (n, 3))
    half[kind == CYLINDER, 1] = half[kind == CYLINDER, 0]
    half[kind == SPHERE] = half[kind == SPHERE, :1]
    return Primitives(kind, R, p, half)


def _fans(F, A, yaw=0.4):
    pitch = np.radians(np.linspace(-5, 30, F))
    origins = np.tile([0.2, -0.1, 0.4], (F, 1))
    forward = np.array([math.cos(yaw), math.sin(yaw), 0])
    right = np.array([math.sin(yaw), -math.cos(yaw), 0])
    axis_x = np.tile(right, (F, 1))
    axis_y = np.cos(pitch)[:, None] * forward + np.sin(pitch)[:, None] * np.array([0, 0, 1.0])
    return origins, axis_x, axis_y, np.radians(np.linspace(40, 140, A))


def _pairwise(prims, origins, directions, max_range):
    """Every (ray, primitive) pair through intersect_pairs, the nearest hit per ray."""
    n, b = len(directions), len(prims)
    origins = np.broadcast_to(origins, directions.shape)
    ray, prim = np.repeat(np.arange(n), b), np.tile(np.arange(b), n)
    t = intersect_pairs(prims, origins[ray], directions[ray], prim).reshape(n, b)
    t = np.where(t <= max_range, t, np.inf)
    hit = np.where(np.isfinite(t.min(axis=1)), np.argmin(t, axis=1), -1)
    return t.min(axis=1), hit


@pytest.mark.parametrize("seed, one_origin", [(3, True), (4, False), (5, True)])
def test_dense_cast_equals_every_pair(seed, one_origin):
    rng = np.random.default_rng(seed)
    prims = _random_world(rng, n=15)
    directions = rng.normal(size=(300, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    origins = (rng.uniform(-3, 3, (1, 3)) if one_origin
               else rng.uniform(-3, 3, (300, 3)))
    origins[:, 2] = np.abs(origins[:, 2]) + 0.1
    rb, hb = _pairwise(prims, origins, directions, 6.0)
    for dense in (True, False):         # (the dense cast chunked; and the grid's walk)
        r, hit = cast_rays(prims, origins, directions, max_range=6.0, chunk=1000, dense=dense)
        np.testing.assert_array_equal(hit, hb)
        np.testing.assert_allclose(r, rb, rtol=1e-9 if not dense else 1e-12)
    assert 0.2 < np.isfinite(r).mean() < 1.0


@pytest.mark.parametrize("seed, n, cell", [(6, 300, None), (7, 400, 0.3), (8, 60, 2.0),
                                           (9, 300, 0.05)])
def test_the_grid_walk_equals_every_pair(seed, n, cell):
    """Building scale (:mod:`mssr_drake.raycast_grid`): each ray walks a grid over the
    primitives — turned and tilted boxes, cylinders, spheres, a half-space, a floor under
    the whole world — and finds what every pair finds, at any cell size; rays from inside
    and outside the grid, up, down, level and along its axes."""
    from mssr_drake.raycast_grid import PrimitiveGrid

    rng = np.random.default_rng(seed)
    world = _random_world(rng, n=n)
    floor = Primitives([BOX], [np.eye(3)], [[0, 0, -0.1]], [[8, 8, 0.05]])   # under z = 0
    prims = Primitives(np.r_[world.kind, floor.kind], np.r_[world.R_WG, floor.R_WG],
                       np.r_[world.p_WG, floor.p_WG], np.r_[world.half, floor.half])
    directions = rng.normal(size=(2000, 3))
    directions[:100, 2] = 0                                     # level
    directions[100:150, 1:] = 0                                 # along x
    directions[150:200, :2] = 0                                 # straight up or down
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    origins = rng.uniform(-9, 9, (2000, 3))
    origins[:, 2] = rng.uniform(0.05, 2.5, 2000)
    grid = PrimitiveGrid(prims, cell)
    r, hit = grid.cast(prims, origins, directions, 12.0)
    rb, hb = _pairwise(prims, origins, directions, 12.0)
    np.testing.assert_array_equal(hit, hb)
    np.testing.assert_allclose(r, rb, rtol=1e-9)
    assert 0.3 < np.isfinite(r).mean() < 1.0
    # and cast_rays takes this path by itself (its own grid: the cell size it chooses)
    r2, h2 = cast_rays(prims, origins, directions, max_range=12.0)
    np.testing.assert_array_equal(h2, hb)
    # on every core (Numba's threads, chunks of rays), the very same
    r3, h3 = grid.cast(prims, origins, directions, 12.0, parallel=True)
    np.testing.assert_array_equal(h3, hit)
    np.testing.assert_array_equal(r3, r)


def test_one_normal_equals_the_vectorised_ones():
    rng = np.random.default_rng(11)
    prims = _random_world(rng, n=20)
    directions = rng.normal(size=(400, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    origin = np.array([0.3, -0.2, 1.0])
    r, hit = cast_rays(prims, origin[None], directions, max_range=20.0)
    ok = hit >= 0
    points = origin + r[ok, None] * directions[ok]
    expected = surface_normals(prims, hit[ok], points)
    got = np.array([surface_normal(prims, int(b), p) for b, p in zip(hit[ok], points)])
    np.testing.assert_allclose(got, expected, atol=1e-12)
    assert len(set(prims.kind[hit[ok]].tolist())) >= 3     # several kinds were hit


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fans_equal_brute_force(seed):
    rng = np.random.default_rng(seed)
    prims = _random_world(rng)
    origins, axis_x, axis_y, angles = _fans(25, 101)
    r, hit = cast_fans(prims, origins, axis_x, axis_y, angles, max_range=8.0)
    d = fan_directions(axis_x, axis_y, angles).reshape(-1, 3)
    rb, hb = cast_rays(prims, np.repeat(origins, angles.size, axis=0), d, max_range=8.0)
    np.testing.assert_array_equal(hit.ravel(), hb)
    np.testing.assert_allclose(r.ravel(), rb, rtol=1e-12)
    assert np.isfinite(rb).mean() > 0.2  # the world is really hit


def test_per_beam_rays_equal_brute_force():
    rng = np.random.default_rng(7)
    prims = _random_world(rng)
    origins, axis_x, axis_y, angles = _fans(20, 181)
    nominal = fan_directions(axis_x, axis_y, angles)
    # Each beam strays a little: its own origin (3 cm) and direction (0.3°).
    beam_origins = origins[:, None, :] + rng.uniform(-0.017, 0.017, nominal.shape)
    beam_directions = nominal + rng.normal(0, 0.003, nominal.shape)
    beam_directions /= np.linalg.norm(beam_directions, axis=2, keepdims=True)
    r, hit = cast_fans(prims, origins, axis_x, axis_y, angles, max_range=8.0,
                       beam_origins=beam_origins, beam_directions=beam_directions)
    rb, hb = cast_rays(prims, beam_origins.reshape(-1, 3), beam_directions.reshape(-1, 3),
                       max_range=8.0)
    np.testing.assert_array_equal(hit.ravel(), hb)
    np.testing.assert_allclose(r.ravel(), rb, rtol=1e-12)


def test_world_from_the_scene_graph():
    world = load_world("models/worlds/lab.sdf")
    assert len(world) >= 50
    kinds = set(world.primitives.kind.tolist())
    assert {BOX, CYLINDER, SPHERE} <= kinds
    assert world.reflective.sum() == 7 and all("reflector" in n for n, r in
                                                zip(world.names, world.reflective) if r)
    assert len(world.landmarks) == 5 and world.landmarks[0]["rgba"][3] == 1.0


def _write(tmp_path, body):
    f = tmp_path / "w.sdf"
    f.write_text('<?xml version="1.0"?><sdf version="1.9"><world name="w">' + body
                 + "</world></sdf>")
    return f


def test_unsupported_shape_is_refused_naming_it(tmp_path):
    f = _write(tmp_path, '<model name="m"><static>true</static><link name="pill">'
               '<collision name="c"><geometry><capsule><radius>0.1</radius><length>1</length>'
               "</capsule></geometry></collision></link></model>")
    with pytest.raises(WorldError, match=r"geometry 'm::c' of link 'm::pill' is a Capsule"):
        load_world(f)


def test_empty_world_and_bad_files_are_refused(tmp_path):
    with pytest.raises(WorldError, match="no collision geometry"):
        load_world(_write(tmp_path, ""))
    with pytest.raises(WorldError, match="not found"):
        load_world(tmp_path / "nope.sdf")
    bad = tmp_path / "bad.sdf"
    bad.write_text("<sdf><world>")
    with pytest.raises(WorldError, match="cannot parse"):
        load_world(bad)


def test_surface_normals_of_a_box():
    prims = primitives(box([0, 0, 0], [1, 2, 3]))
    n = surface_normals(prims, [0, 0, -1], np.array([[1.0, 0.5, 0.2], [0.2, -2.0, 1.0],
                                                     [9, 9, 9]]))
    np.testing.assert_allclose(n, [[1, 0, 0], [0, -1, 0], [0, 0, 0]], atol=1e-12)
