"""The height-band projection (fig. 4-5): what a scan marks and clears on the map."""

import math

import numpy as np
import pytest

from mssr_drake.messages import LaserScan, OccupancyGrid
from mssr_drake.scenario import MapParams
from mssr_drake.systems.navigation.projection_math import (
    band_segments,
    clear_along,
    in_band,
    integrate_frame,
)
from mssr_drake.world import load_robot_geometry


def test_band_is_open_interval():
    p = MapParams()
    z = np.array([[0, 0, 0.8], [0, 0, 0.81], [0, 0, 1.19], [0, 0, 1.2], [np.nan] * 3])
    np.testing.assert_array_equal(in_band(z, p), [False, True, True, False, False])


def test_band_segment_of_an_upward_beam():
    p = MapParams()
    s = math.sin(math.radians(30))
    d = np.array([[math.cos(math.radians(30)), 0, s]])
    t_in, t_out = band_segments(np.array([[0, 0, 0.4]]), d, np.array([10.0]), p)
    assert t_in[0] == pytest.approx(0.4 / s) and t_out[0] == pytest.approx(0.8 / s)


def test_clear_along_marks_the_crossed_cells():
    grid = OccupancyGrid.empty((0, 0), 0.1, 2.0, 1.0)
    clear_along(grid, np.array([[0.05, 0.55, 1.0]]), np.array([[1.0, 0, 0]]),
                np.array([0.0]), np.array([1.0]))
    row = grid.free[0, 5]
    assert np.all(row[:11] > 0) and row[11:].sum() == 0
    assert grid.free.sum() == grid.free[0, 5].sum()


def _scan(ranges, pitch_deg, angles_deg=(90.0,), words=None):
    n = len(ranges)
    ranges = np.asarray(ranges, float)
    if words is None:                  # the device's words: mm, or the no-echo code
        words = np.where(np.isfinite(ranges), np.round(np.nan_to_num(ranges) * 1000), 0x1FFF)
    return LaserScan(frame=0, time=1.0, sweep_frame=True, angles=np.radians(angles_deg),
                     beam_times=np.ones(n), pitch=np.radians(np.full(n, pitch_deg)),
                     words=np.asarray(words, np.uint16), ranges=ranges,
                     reflector=np.zeros(n, np.uint8))


def test_in_band_return_marks_its_cell_and_clears_before_it():
    geometry = load_robot_geometry()
    p = MapParams(hit_threshold=1)
    grid = OccupancyGrid.empty((-1, -1), 0.05, 6.0, 2.0, hit_threshold=1)
    # A beam up at 10°: it is in the band from 2.3 m to 4.5 m ahead; it returns at 3 m.
    scan = _scan([3.0 / math.cos(math.radians(10))], 10.0)
    points, band = integrate_frame(grid, scan, np.zeros((1, 3)), geometry, p, max_range=8.0)
    assert band[0] and points[0, 2] == pytest.approx(0.4 + 3.0 * math.tan(math.radians(10)),
                                                     abs=0.01)
    row, col, _ = grid.cell_of(points[:, :2])
    assert grid.occupied()[row[0], col[0]]
    free_cols = np.flatnonzero(grid.free[0, row[0]])
    x_free = grid.origin[0] + (free_cols + 0.5) * grid.resolution
    assert x_free.min() > 2.0 and x_free.max() < points[0, 0]


def test_out_of_band_return_still_clears_the_band():
    """The classic costmap bug drops out-of-band returns; here they clear what they crossed."""
    geometry = load_robot_geometry()
    p = MapParams()
    grid = OccupancyGrid.empty((-1, -1), 0.05, 8.0, 2.0)
    scan = _scan([4.0], 30.0)          # up at 30°: returns at z ≈ 2.4 m, above the band
    points, band = integrate_frame(grid, scan, np.zeros((1, 3)), geometry, p, max_range=8.0)
    assert not band[0]
    assert grid.hits.sum() == 0 and grid.free.sum() >= 10


def test_no_echo_clears_to_max_range_if_so_set():
    geometry = load_robot_geometry()
    grid = OccupancyGrid.empty((-1, -1), 0.05, 10.0, 2.0)
    integrate_frame(grid, _scan([np.nan], 5.0), np.zeros((1, 3)), geometry, MapParams(),
                    max_range=8.0)
    assert grid.free.sum() > 0
    grid2 = OccupancyGrid.empty((-1, -1), 0.05, 10.0, 2.0)
    integrate_frame(grid2, _scan([np.nan], 5.0), np.zeros((1, 3)), geometry,
                    MapParams(clear_on_no_echo=False), max_range=8.0)
    assert grid2.free.sum() == 0


def test_a_slab_in_the_band_is_never_free():
    """A beam over a table top clears the layers above it, not the table's."""
    geometry = load_robot_geometry()
    p = MapParams(hit_threshold=1)
    grid = OccupancyGrid.empty((-1, -1), 0.05, 6.0, 2.0, hit_threshold=1, band=(0.8, 1.2),
                               layer_height=0.01, max_unseen_gap=0.03)
    # Up at 10°: the band from 2.3 m to 4.5 m ahead, the beam at 0.9 m near 2.9 m.
    integrate_frame(grid, _scan([np.nan], 10.0), np.zeros((1, 3)), geometry, p, max_range=8.0)
    assert grid.known_free().sum() == 0          # one beam sees a few of each cell's layers
    assert grid.free.sum() > 0
    # A table top: every layer seen but the 4 cm from 0.86 to 0.90 m.
    free = np.ones_like(grid.free)
    free[6:10, 20, 60] = False
    grid.set_counts(free=free)
    assert not grid.known_free()[20, 60] and grid.known_free()[20, 61]
    hits = np.zeros(grid.shape)
    hits[20, 70] = 1                             # one in-band return below the threshold of 2
    grid.set_counts(hits=hits)
    grid.hit_threshold = 2
    assert not grid.known_free()[20, 70] and not grid.occupied()[20, 70]


def test_hit_threshold():
    grid = OccupancyGrid.empty((0, 0), 1.0, 3.0, 1.0, hit_threshold=2)
    grid.add_hits(np.array([[0.5, 0.5], [1.5, 0.5], [1.5, 0.5]]))
    assert grid.occupied().tolist() == [[False, True, False]]


def test_a_beam_without_a_range_for_another_reason_clears_nothing():
    """Dazzle, or a beam the host's check dropped (its range NaN, its word a range as it
    came): no proof of free space, unlike no echo or an echo beyond the maximum."""
    geometry = load_robot_geometry()
    for word, clears in ((0x1FFF, True), (0x1FF7, True), (0x1FFE, False), (3210, False)):
        grid = OccupancyGrid.empty((-1, -1), 0.05, 10.0, 2.0)
        integrate_frame(grid, _scan([np.nan], 5.0, words=[word]), np.zeros((1, 3)), geometry,
                        MapParams(), max_range=8.0)
        assert (grid.free.sum() > 0) == clears, hex(word)


def test_the_projector_takes_in_each_new_frame_once_and_not_while_lost(robot_geometry):
    """The HeightBandProjector alone, its scan and pose from sources: the in-band return of a
    sweep frame lands in its map and its cloud, once; with a localization status that is
    not tracking, nothing is drawn."""
    from pydrake.common.value import AbstractValue
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantValueSource, ConstantVectorSource

    from mssr_drake.messages import LOST, TRACKING, LocalizationStatus
    from mssr_drake.systems.navigation.projection import HeightBandProjector

    scan = _scan([3.0 / math.cos(math.radians(10))], 10.0)          # in the band at 3 m
    for state, drawn in ((None, True), (TRACKING, True), (LOST, False)):
        builder = DiagramBuilder()
        grid = OccupancyGrid.empty((-1, -1), 0.05, 6.0, 2.0, hit_threshold=1)
        projector = builder.AddSystem(HeightBandProjector(
            geometry=robot_geometry, params=MapParams(hit_threshold=1), grid=grid,
            period=0.1, max_range=8.0))
        frames = builder.AddSystem(ConstantValueSource(AbstractValue.Make(scan)))
        pose = builder.AddSystem(ConstantVectorSource([0.0, 0.0, 0.0]))
        builder.Connect(frames.get_output_port(), projector.GetInputPort("scan"))
        builder.Connect(pose.get_output_port(), projector.GetInputPort("pose"))
        if state is not None:
            status = LocalizationStatus(*([0.0] * len(LocalizationStatus._fields)))
            status = builder.AddSystem(ConstantVectorSource(list(status._replace(state=state))))
            builder.Connect(status.get_output_port(),
                            projector.GetInputPort("localization_status"))
        simulator = Simulator(builder.Build())
        simulator.AdvanceTo(0.35)                          # four updates, one frame
        context = projector.GetMyContextFromRoot(simulator.get_context())
        cloud = projector.GetOutputPort("point_cloud").Eval(context)
        grid = projector.GetOutputPort("occupancy_grid").Eval(context)
        assert len(cloud.points_W) == (1 if drawn else 0), state
        assert grid.occupied().sum() == (1 if drawn else 0), state
        if drawn:
            assert cloud.points_W[0, 0] == pytest.approx(3.0 + robot_geometry.p_BP[0]
                                                         + robot_geometry.p_PL[0], abs=0.05)


def test_a_clearing_the_planner_asks_for_forgets_every_sensed_return_not_the_known_map(
        robot_geometry):
    """A planner's clearing (its ``clearings`` counted up: a way waited for long) forgets the
    sensors' returns all over the map, the known map's walls kept — as Nav2's recovery
    clears its global costmap: a person's trace across a door 7.5 m up a corridor, where no
    beam from the robot passed it again, closed the way, beyond the 3 m cleared before."""
    from pydrake.common.value import AbstractValue
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantValueSource, ConstantVectorSource

    from mssr_drake.messages import PlannerState
    from mssr_drake.systems.navigation.projection import HeightBandProjector

    def cleared(clearings):
        grid = OccupancyGrid.empty((-10.0, -10.0), 0.1, 20.0, 20.0, 1, band=(0.05, 1.2),
                                   layer_height=0.1, max_unseen_gap=0.0, clear_moved=True,
                                   moved_decay=5.0)
        grid.add_hits([[5.05, 0.05]])                                 # the known map's wall
        grid.add_hits([[1.05, 0.05], [8.05, 7.55]], [0.9, 0.9], t=0.0)   # near and far
        builder = DiagramBuilder()
        projector = builder.AddSystem(HeightBandProjector(
            geometry=robot_geometry, params=MapParams(hit_threshold=1, moved_decay=5.0),
            grid=grid.frozen(), period=0.1, max_range=8.0))
        for port, value in (("scan", LaserScan()),
                            ("planner", PlannerState(clearings=clearings))):
            source = builder.AddSystem(ConstantValueSource(AbstractValue.Make(value)))
            builder.Connect(source.get_output_port(), projector.GetInputPort(port))
        pose = builder.AddSystem(ConstantVectorSource([0.0, 0.0, 0.0]))
        builder.Connect(pose.get_output_port(), projector.GetInputPort("pose"))
        simulator = Simulator(builder.Build())
        simulator.AdvanceTo(0.15)
        out = projector.GetOutputPort("occupancy_grid").Eval(
            projector.GetMyContextFromRoot(simulator.get_context()))
        return [bool(out.occupied()[out.cell_of(np.array([xy]))[0][0],
                                    out.cell_of(np.array([xy]))[1][0]])
                for xy in ((5.05, 0.05), (1.05, 0.05), (8.05, 7.55))]

    assert cleared(0) == [True, True, True]
    assert cleared(1) == [True, False, False]          # (the wall kept; both traces gone)
