"""``mssr world from-map``: a ROS map_server map made into a world.

The map is read as map_server documents it (the ROS wiki's "Value Interpretation", Nav2's
``map_io.cpp``), not as our own ``save_map`` writes it: the cases below are the documents'
rules, in images written here by hand (PGM, 16-bit PGM, PNG with alpha) and a YAML in the
form map_saver writes."""

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from mssr_drake.cli import main
from mssr_drake.map_world import occupied_rectangles, sample_floor_plan, world_from_map
from mssr_drake.maps import (
    FREE,
    OCCUPIED,
    UNKNOWN,
    MapError,
    classify,
    read_ros_map,
    save_image_map,
)
from mssr_drake.world import load_world

#: map_saver's YAML (ROS 1), as it writes it.
MAP_SAVER_YAML = """image: {image}
resolution: {resolution:f}
origin: [{x:f}, {y:f}, {yaw:f}]
negate: {negate}
occupied_thresh: 0.65
free_thresh: 0.196
"""


def _covered(rects, shape):
    count = np.zeros(shape, int)
    for r0, c0, r1, c1 in rects:
        count[r0:r1, c0:c1] += 1
    return count


@settings(max_examples=200, deadline=None)
@given(arrays(bool, st.tuples(st.integers(1, 24), st.integers(1, 24)),
              elements=st.booleans()))
def test_the_rectangles_cover_the_cells_exactly(mask):
    """Every occupied cell once, no free cell: none added, none lost."""
    rects = occupied_rectangles(mask)
    count = _covered(rects, mask.shape)
    np.testing.assert_array_equal(count, mask.astype(int))
    assert np.all(rects[:, 2] > rects[:, 0]) and np.all(rects[:, 3] > rects[:, 1])


def test_walls_make_few_rectangles():
    mask = np.zeros((100, 200), bool)
    mask[:3], mask[-3:], mask[:, :3], mask[:, -3:] = True, True, True, True
    mask[:, 100:103] = True
    mask[40:60, 100:103] = False                     # a door
    assert len(occupied_rectangles(mask)) == 6       # 2 long walls, 2 short, 2 halves


@pytest.mark.parametrize("mode, negate, x, alpha, expected", [
    # trinary: occ = (255 - x) / 255; > 0.65 occupied, < 0.196 free, else unknown
    ("trinary", 0, 0, None, OCCUPIED), ("trinary", 0, 254, None, FREE),
    ("trinary", 0, 205, None, UNKNOWN), ("trinary", 0, 89, None, OCCUPIED),   # occ 0.651
    ("trinary", 0, 90, None, UNKNOWN),                                         # occ 0.647
    ("trinary", 0, 206, None, FREE),                                           # occ 0.192
    ("trinary", 1, 0, None, FREE), ("trinary", 1, 255, None, OCCUPIED),        # negate: occ = x/255
    # trinary with alpha: the alpha is averaged in with the colour (map_io.cpp)
    ("trinary", 0, 255, 0, UNKNOWN),                                           # shade 0.75
    # scale: transparent is unknown; between the thresholds a cost (no wall)
    ("scale", 0, 150, None, FREE), ("scale", 0, 0, 128, UNKNOWN), ("scale", 0, 0, 255, OCCUPIED),
    # raw: the value is the occupancy in percent; above 100 unknown
    ("raw", 0, 0, None, FREE), ("raw", 0, 100, None, OCCUPIED), ("raw", 0, 66, None, OCCUPIED),
    ("raw", 0, 65, None, FREE), ("raw", 0, 255, None, UNKNOWN), ("raw", 0, 101, None, UNKNOWN),
])
def test_pixels_read_as_map_server_reads_them(mode, negate, x, alpha, expected):
    shade = np.array([[x / 255.0]])
    a = None if alpha is None else np.array([[alpha / 255.0]])
    assert classify(shade, a, mode=mode, negate=bool(negate))[0, 0] == expected


def test_a_map_saver_map_in_pgm_png_and_16_bit(tmp_path):
    """The same 3 × 4 map (top row first: a wall, unknown, free) as a PGM, a grey PNG and
    a 16-bit PNG reads the same; row 0 is the image's bottom row. In an opaque RGBA PNG the
    trinary mode averages the alpha in (map_server and Nav2 both): its unknown grey 205
    reads as free."""
    from PIL import Image

    grey = np.array([[0, 0, 0, 0], [205, 205, 254, 254], [254, 254, 254, 0]], np.uint8)
    expected = np.array([[FREE, FREE, FREE, OCCUPIED], [UNKNOWN, UNKNOWN, FREE, FREE],
                         [OCCUPIED] * 4])
    (tmp_path / "m.pgm").write_bytes(b"P5\n# CREATOR: map_saver.cpp 0.050 m/pix\n4 3\n255\n"
                                     + grey.tobytes())
    Image.fromarray(grey, "L").save(tmp_path / "m.png")
    Image.fromarray(np.dstack([grey] * 3 + [np.full_like(grey, 255)]), "RGBA").save(
        tmp_path / "rgba.png")
    Image.fromarray(grey.astype(np.uint16) * 257).save(tmp_path / "m16.png")
    for image in ("m.pgm", "m.png", "m16.png", "rgba.png"):
        (tmp_path / f"{image}.yaml").write_text(MAP_SAVER_YAML.format(
            image=image, resolution=0.05, x=-1.2, y=3.4, yaw=0.0, negate=0))
        m = read_ros_map(tmp_path / f"{image}.yaml")
        np.testing.assert_array_equal(
            m.cells, np.where(expected == UNKNOWN, FREE, expected) if image == "rgba.png"
            else expected, err_msg=image)
        assert m.resolution == 0.05 and m.origin == (-1.2, 3.4, 0.0)


@pytest.fixture(scope="module")
def building(tmp_path_factory):
    """A 30 m × 50 m floor plan at 5 cm (rooms, doors, a corridor, desks, columns,
    speckle), made a world."""
    out = tmp_path_factory.mktemp("building")
    save_image_map(sample_floor_plan(30.0, 50.0, 0.05), out / "plan", 0.05, (-15.5, -25.5, 0.0))
    assert main(["world", "from-map", str(out / "plan.yaml"), "--out", str(out / "world"),
                 "--quiet"]) == 0
    return out


def _cell_centres(ros_map):
    rows, cols = ros_map.cells.shape
    c, r = np.meshgrid(np.arange(cols), np.arange(rows))
    return ros_map.to_world(np.stack([(c + 0.5) * ros_map.resolution,
                                      (r + 0.5) * ros_map.resolution], axis=-1))


def _world_occupies(world, xy, z=1.0):
    """Which of the points (..., 2) at height z lie in a wall (not the floor)."""
    shape = xy.shape[:-1]
    flat = np.column_stack([xy.reshape(-1, 2), np.full(int(np.prod(shape)), z)])
    return (world.contains(flat) >= 0).reshape(shape)


def test_a_building_becomes_a_world_of_its_cells(building):
    summary = json.loads((building / "world" / "summary.json").read_text())
    ros_map = read_ros_map(building / "plan.yaml")
    world = load_world(building / "world" / "world.sdf")
    assert summary["boxes"] == len(world) - 1                       # and the floor
    assert summary["cells"]["walls"] == int(np.sum(ros_map.cells == OCCUPIED))
    assert summary["cells"]["rows"] == 1020 and summary["cells"]["cols"] == 620
    assert summary["bounds"]["x"] == pytest.approx([-15.5, 15.5])
    assert summary["bounds"]["y"] == pytest.approx([-25.5, 25.5])
    # every cell centre is inside a box exactly where the map is occupied
    np.testing.assert_array_equal(_world_occupies(world, _cell_centres(ros_map)),
                                  ros_map.cells == OCCUPIED)
    assert (building / "world" / "world.png").stat().st_size > 10_000


@pytest.mark.parametrize("resolution", [0.03, 0.1])
def test_other_resolutions_and_a_turned_origin(tmp_path, resolution):
    """At 3 cm and 10 cm, with the map turned by 30° about an origin off zero: the boxes
    are turned with it."""
    save_image_map(sample_floor_plan(12.0, 9.0, resolution), tmp_path / "plan", resolution,
                   (4.0, -2.0, math.radians(30)))
    summary = world_from_map(tmp_path / "plan.yaml", tmp_path / "w", wall_height=1.5)
    ros_map = read_ros_map(tmp_path / "plan.yaml")
    world = load_world(tmp_path / "w" / "world.sdf")
    centres = _cell_centres(ros_map)
    np.testing.assert_array_equal(_world_occupies(world, centres, z=1.0),
                                  ros_map.cells == OCCUPIED)
    assert not _world_occupies(world, centres, z=1.6).any()        # 1.5 m tall
    assert summary["boxes"] == len(world) - 1


def test_unknown_cells_are_walls_if_asked(tmp_path):
    grey = np.full((20, 30), 254, np.uint8)
    grey[5:10, 5:15] = 205
    grey[0] = 0
    save_image_map(grey, tmp_path / "m", 0.1, (0, 0, 0))
    free = world_from_map(tmp_path / "m.yaml", tmp_path / "free")
    walls = world_from_map(tmp_path / "m.yaml", tmp_path / "walls", unknown="occupied")
    assert free["cells"]["walls"] == 30 and walls["cells"]["walls"] == 30 + 50
    assert free["boxes"] == 1 and walls["boxes"] == 2


def test_the_map_mssr_map_saves_comes_back_as_its_world(tmp_path):
    """Round trip: the map `mssr map` writes, fed back through from-map, gives a world whose
    boxes are its occupied cells."""
    assert main(["map", "--world", "table_room", "--pose", "-1,0,0", "--out",
                 str(tmp_path / "map"), "--quiet"]) == 0
    assert main(["world", "from-map", str(tmp_path / "map" / "map.yaml"), "--out",
                 str(tmp_path / "world"), "--quiet"]) == 0
    ros_map = read_ros_map(tmp_path / "map" / "map.yaml")
    world = load_world(tmp_path / "world" / "world.sdf")
    np.testing.assert_array_equal(_world_occupies(world, _cell_centres(ros_map)),
                                  ros_map.cells == OCCUPIED)


def test_a_turned_map_is_no_navigation_grid(tmp_path):
    from mssr_drake.maps import load_map

    save_image_map(np.zeros((4, 4), np.uint8), tmp_path / "m", 0.1, (0, 0, 0.5))
    with pytest.raises(MapError, match="turned"):
        load_map(tmp_path / "m.yaml")


def test_navigation_through_a_door_of_a_map_made_world(tmp_path):
    """Two rooms and a door, 10 m × 6 m: `mssr navigate` from one room to the other."""
    grey = np.full((120, 200), 254, np.uint8)
    grey[:3], grey[-3:], grey[:, :3], grey[:, -3:] = 0, 0, 0, 0
    grey[:, 100:103] = 0
    grey[50:75, 100:103] = 254
    save_image_map(grey, tmp_path / "rooms", 0.05, (0, 0, 0))
    world = tmp_path / "w" / "world.sdf"
    assert main(["world", "from-map", str(tmp_path / "rooms.yaml"), "--out",
                 str(tmp_path / "w"), "--quiet"]) == 0
    assert main(["navigate", "--world", str(world), "--start", "2.5,3,0", "--goal", "7.5,3,0",
                 "--out", str(tmp_path / "nav"), "--quiet"]) == 0
    summary = json.loads((tmp_path / "nav" / "summary.json").read_text())
    run = summary["runs"][0] if "runs" in summary else summary
    assert run["reached_goal"] and run["collisions"] == 0


def test_a_large_worlds_collision_checks_see_what_the_whole_model_sees(tmp_path, monkeypatch):
    """From LOCAL_MODEL_MIN geometries on, the checks build a model of the world near the
    poses only (SceneGraph's memory grows with the square of the geometries): the
    clearances, the nearest geometry and the overlaps are those of the whole world's."""
    from mssr_drake import world as world_module
    from mssr_drake.world import ClearanceChecker, robot_collisions

    save_image_map(sample_floor_plan(12.0, 16.0, 0.05, speckle=400), tmp_path / "plan", 0.05,
                   (-6.5, -8.5, 0.0))
    made = world_from_map(tmp_path / "plan.yaml", tmp_path / "w")
    path = tmp_path / "w" / "world.sdf"
    assert made["boxes"] >= world_module.LOCAL_MODEL_MIN
    rng = np.random.default_rng(3)
    poses = np.column_stack([rng.uniform(-5.5, 5.5, 40), rng.uniform(-7.5, 7.5, 40),
                             rng.uniform(-np.pi, np.pi, 40)])
    track = np.column_stack([np.linspace(-0.5, 0.5, 300), np.linspace(-7, 7, 300),
                             np.full(300, 1.5)])
    local = ClearanceChecker(path)
    assert local.local
    got = [local.clearance(p) for p in poses]
    got_track = local.along(track)
    got_hits = [robot_collisions(path, p) for p in poses[:10]]
    monkeypatch.setattr(world_module, "LOCAL_MODEL_MIN", 10**9)     # the whole world's model
    whole = ClearanceChecker(path)
    assert not whole.local
    for (d, name), pose in zip(got, poses):
        d_whole, name_whole = whole.clearance(pose)
        assert d == pytest.approx(d_whole, abs=1e-4) and name == name_whole   # (FCL: µm)
    np.testing.assert_allclose(got_track[0], whole.along(track)[0], atol=1e-4)
    for hits, pose in zip(got_hits, poses[:10]):
        whole_hits = robot_collisions(path, pose)
        assert [h[:2] for h in hits] == [h[:2] for h in whole_hits]
        np.testing.assert_allclose([h[2] for h in hits], [h[2] for h in whole_hits], atol=1e-6)
    assert any(d < 0 for d, _ in got) and any(d > 0.1 for d, _ in got)


@pytest.mark.parametrize("yaw", [0.0, math.pi / 2])
def test_world_png_is_drawn_in_world_metres(yaw):
    # a 4 m x 2 m map whose origin lies at (-10, 5): the axes span the world's coordinates
    # (what --start and --goal take), not the cells' from the map's corner
    from pathlib import Path

    from mssr_drake.map_world import world_figure
    from mssr_drake.maps import FREE, OCCUPIED, RosMap
    from mssr_drake.plotting import plt

    cells = np.full((40, 80), FREE, np.int8)
    cells[:, :2] = OCCUPIED
    ros_map = RosMap(path=Path("m.yaml"), image=Path("m.pgm"), cells=cells, resolution=0.05,
                     origin=(-10.0, 5.0, yaw))
    fig = world_figure(ros_map, occupied_rectangles(cells == OCCUPIED))
    ax = fig.axes[0]
    corners = ros_map.to_world(np.array([[0, 0], [4, 0], [0, 2], [4, 2]], float))
    np.testing.assert_allclose(ax.get_xlim(), (corners[:, 0].min(), corners[:, 0].max()))
    np.testing.assert_allclose(ax.get_ylim(), (corners[:, 1].min(), corners[:, 1].max()))
    assert "X [m]" in ax.get_xlabel() and "world" in ax.get_xlabel()
    # the wall (the first two columns of cells) is drawn where the world has it
    box = ax.collections[0].get_paths()[0].get_extents(ax.collections[0].get_transform()
                                                        - ax.transData)
    wall = ros_map.to_world(np.array([[0.0, 0.0], [0.1, 2.0]]))
    np.testing.assert_allclose(sorted([box.x0, box.x1]), sorted(wall[:, 0]), atol=1e-9)
    plt.close(fig)
