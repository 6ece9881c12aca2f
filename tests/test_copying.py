"""The cheap deep copies of the states Drake clones at every update."""

import copy
import math
import pickle

import numpy as np
import pytest

from mssr_drake.copying import CheapCopy, copy_value, freeze
from mssr_drake.messages import OccupancyGrid, PointCloud
from mssr_drake.systems.navigation.ekf import EkfState


def test_a_copy_is_deep_for_everything_that_can_change():
    s = EkfState(x=np.zeros(7), P=np.eye(7), last_used_at={"camera": np.ones(7)})
    c = copy.deepcopy(s)
    c.x[0] = 1.0
    c.P[1, 1] = 5.0
    c.counts["compass"] = c.counts["compass"].added(accepted=3)
    c.last_seq["camera"] = 9
    c.last_used_at["camera"][2] = 7.0
    assert s.x[0] == 0.0 and s.P[1, 1] == 1.0 and s.counts["compass"].accepted == 0
    assert s.last_seq["camera"] == -1 and s.last_used_at["camera"][2] == 1.0
    assert type(c) is EkfState and dict(c.__dict__).keys() == dict(s.__dict__).keys()


def test_the_filter_state_copies_every_field_it_has():
    # EkfState copies itself by hand: a new field must be added to its __deepcopy__ (the
    # scalars, the tuples and wheels are shared; everything else is listed there).
    import dataclasses as dc

    assert {f.name for f in dc.fields(EkfState)} == {
        "x", "P", "time_valid", "last_seq", "counts", "odometry_invalid", "last_used_at",
        "last_nis", "nis_sum", "odometry", "history", "lag", "landmark_bearings", "wheel_speeds",
        "wheels", "relocalizations", "last_reset_seq", "reset_time",
        "matches_since_reset"}


def test_frozen_arrays_are_shared_and_cannot_change():
    grid = OccupancyGrid.empty((0, 0), 0.1, 20.0, 10.0)
    grid.add_hits(np.array([[0.05, 0.05], [15.0, 5.0]]))          # two tiles of 64 × 64
    grid.frozen()
    c = copy.deepcopy(grid)
    assert c.hit_tiles[(0, 0)] is grid.hit_tiles[(0, 0)]
    with pytest.raises(ValueError):
        c.hits[0, 0] = 3
    with pytest.raises(ValueError, match="frozen"):
        c.add_hits(np.array([[0.05, 0.05]]))
    changeable = grid.copy()
    changeable.add_hits(np.array([[0.05, 0.05]]))
    assert grid.hits[0, 0] == 1 and changeable.hits[0, 0] == 2
    # the write copied the one tile it changed; the other is still shared
    assert changeable.hit_tiles[(0, 0)] is not grid.hit_tiles[(0, 0)]
    assert changeable.hit_tiles[(0, 2)] is grid.hit_tiles[(0, 2)]
    cloud = PointCloud().extended(np.ones((4, 3)), 0, np.ones(4, bool), np.zeros(4, np.uint8))
    assert copy.deepcopy(cloud).points_W is cloud.points_W


def test_the_occupied_count_kept_per_tile_follows_every_write_and_copy():
    rng = np.random.default_rng(5)
    grid = OccupancyGrid.empty((0, 0), 0.1, 20.0, 10.0, 2, band=(0.8, 1.2), layer_height=0.1,
                               clear_moved=True, moved_decay=1.0)
    grids = [grid]
    for step in range(40):
        g = grids[-1].copy()
        xy = rng.uniform(0, [20, 10], (30, 2))
        g.add_hits(xy, rng.uniform(0.8, 1.2, 30), t=0.1 * step)
        g.add_free(rng.uniform(0, [20, 10], (200, 2)), rng.uniform(0.8, 1.2, 200))
        g.forget_stale(0.1 * step)
        if step == 20:
            g.set_counts(hits=(rng.random(g.shape) < 0.1) * 2)
        grids.append(g.frozen())
        assert g.occupied_count() == int(g.occupied().sum())
    for g in grids:                              # (the older ones unchanged by the newer)
        assert g.occupied_count() == int(g.occupied().sum())


def test_a_read_only_view_is_copied_not_shared():
    base = np.arange(6.0)
    view = base[:3]
    freeze(view)
    out = copy_value(view)
    assert out is not view
    base[0] = 5.0
    assert out[0] == 0.0


def test_other_objects_fall_back_to_deepcopy():
    class Thing:
        def __init__(self):
            self.items = [np.zeros(2)]

    class Holder(CheapCopy):
        def __init__(self):
            self.thing, self.pair = Thing(), (np.zeros(1), "a")

    h = Holder()
    c = copy.deepcopy(h)
    c.thing.items[0][0] = 1.0
    c.pair[0][0] = 2.0
    assert h.thing.items[0][0] == 0.0 and h.pair[0][0] == 0.0


def test_eval_optional_reads_a_port_or_says_it_has_no_value():
    from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem

    from mssr_drake.systems.ports import eval_optional

    class Reader(LeafSystem):
        def __init__(self):
            LeafSystem.__init__(self)
            self.port = self.DeclareVectorInputPort("u", 1)

    class Failing(LeafSystem):
        def __init__(self):
            LeafSystem.__init__(self)
            self.DeclareVectorOutputPort("y", BasicVector(1), self._fail)

        def _fail(self, context, out):
            raise RuntimeError("the sensor broke")

    reader = Reader()
    context = reader.CreateDefaultContext()
    assert eval_optional(reader.port, context) is None
    reader.port.FixValue(context, [2.0])
    assert eval_optional(reader.port, context)[0] == 2.0
    builder = DiagramBuilder()
    reader, failing = builder.AddSystem(Reader()), builder.AddSystem(Failing())
    builder.Connect(failing.get_output_port(), reader.port)
    diagram = builder.Build()
    root = diagram.CreateDefaultContext()
    with pytest.raises(RuntimeError, match="the sensor broke"):     # not taken for "no value"
        eval_optional(reader.port, reader.GetMyContextFromRoot(root))


def test_a_cloud_extends_its_buffer_in_place_and_its_elders_see_what_they_saw():
    """PointCloud.extended grows one buffer by doubling: each cloud is what the frames up to
    it made, whatever was extended after it — from it, twice, or from an older one."""
    rng = np.random.default_rng(3)
    frames = [rng.normal(size=(int(rng.integers(0, 400)), 3)) for _ in range(30)]
    for f in frames[::3]:
        f[: len(f) // 4] = np.nan                       # returns that are no points
    clouds = [PointCloud()]
    for k, f in enumerate(frames):
        clouds.append(clouds[-1].extended(f, k, f[:, 2] > 0, np.zeros(len(f), np.uint8)))
    left = clouds[7].extended(np.ones((5, 3)), 100, np.ones(5, bool), np.zeros(5, np.uint8))
    right = clouds[7].extended(np.zeros((2, 3)), 200, np.ones(2, bool), np.zeros(2, np.uint8))
    for k, cloud in enumerate(clouds):
        kept = [f[np.all(np.isfinite(f), axis=1)] for f in frames[:k]]
        expected = np.concatenate(kept) if kept else np.zeros((0, 3))
        np.testing.assert_array_equal(cloud.points_W, expected)
        assert cloud.frames == k and not cloud.points_W.flags.writeable
        assert copy.deepcopy(cloud) is cloud
    assert list(left.frame[-5:]) == [100] * 5 and list(right.frame[-2:]) == [200] * 2
    np.testing.assert_array_equal(left.points_W[:-5], clouds[7].points_W)
    back = pickle.loads(pickle.dumps(clouds[-1]))
    np.testing.assert_array_equal(back.points_W, clouds[-1].points_W)
    assert len(pickle.dumps(clouds[1])) < 2 * clouds[1].points_W.nbytes + 4096  # no spare room


class _LookAtEveryTile(dict):
    """A grid's ``_stale_from`` that says every tile may be stale now."""

    def get(self, key, default=None):
        return -math.inf           # (now - -inf: every tile's decay is up)


def test_forgetting_passes_by_only_the_tiles_with_nothing_stale_yet():
    """forget_stale skips a tile until its earliest crossed cell's decay is up (kept over
    every write and copy): the same grid as one that looks at every tile each time."""
    rng = np.random.default_rng(8)
    kw = dict(band=(0.8, 1.2), layer_height=0.1, clear_moved=True, moved_decay=1.0)
    fast = OccupancyGrid.empty((0, 0), 0.1, 20.0, 10.0, 2, **kw)
    slow = OccupancyGrid.empty((0, 0), 0.1, 20.0, 10.0, 2, **kw)
    for step in range(80):
        t = 0.1 * step
        xy = rng.uniform(0, [20, 10], (30, 2))
        z = rng.uniform(0.8, 1.2, 30)
        free = rng.uniform(0, [20, 10], (300, 2))
        zf = rng.uniform(0.8, 1.2, 300)
        passed = rng.uniform(0, [20, 10], (300, 2))
        around = rng.uniform(0, [20, 10])
        for g in (fast, slow):
            g.add_hits(xy, z, t=t)
            g.add_free(free, zf, returns=xy[:5])
            g.mark_passed(passed, returns=xy[5:10])
            if step % 17 == 0:
                g.forget_around(around, 1.0)
        slow._stale_from = _LookAtEveryTile()
        for g in (fast, slow):
            g.forget_stale(t)
        np.testing.assert_array_equal(fast.hits, slow.hits)
        if step % 10 == 0:
            fast = fast.frozen().copy()                    # (kept over copies)
    assert fast.hits.sum() > 0 and (fast.hits > 0).sum() < 3000
