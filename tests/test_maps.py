"""The map_server files: a round trip, and files that are no map."""

import numpy as np
import pytest

from mssr_drake.maps import MapError, load_map, save_map
from mssr_drake.messages import OccupancyGrid


def test_map_server_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    grid = OccupancyGrid.empty((-2.5, 1.25), 0.05, 3.0, 2.0)
    grid.set_counts(hits=rng.integers(0, 4, grid.shape),
                    free=rng.integers(0, 2, grid.free.shape).astype(bool))
    pgm, yaml_path = save_map(grid, tmp_path / "m")
    text = yaml_path.read_text()
    assert ("image: m.pgm" in text and "resolution: 0.05" in text
            and "origin: [-2.5, 1.25, 0.0]" in text)
    assert pgm.read_bytes().startswith(b"P5")
    back = load_map(yaml_path)
    np.testing.assert_array_equal(back.trinary(), grid.trinary())
    np.testing.assert_allclose(back.origin, grid.origin)


def test_bad_map_files(tmp_path):
    (tmp_path / "m.yaml").write_text("image: missing.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    with pytest.raises(MapError, match="cannot read"):
        load_map(tmp_path / "m.yaml")
    (tmp_path / "b.yaml").write_text("resolution: 0.05\n")
    with pytest.raises(MapError, match="not a map_server YAML"):
        load_map(tmp_path / "b.yaml")
