"""mssr map: its outputs, and what it refuses."""

import json

import numpy as np
import pytest

from drawings import check_diagram_svg
from mssr_drake.cli import main
from mssr_drake.maps import load_map


@pytest.fixture(scope="module")
def table_map(tmp_path_factory):
    out = tmp_path_factory.mktemp("table")
    assert main(["map", "--world", "models/worlds/table_room.sdf", "--pose", "-1,0,0",
                 "--out", str(out)]) == 0
    return out


def test_map_command_outputs(table_map):
    summary = json.loads((table_map / "summary.json").read_text())
    for key in ("points", "points_in_band", "occupied_cells", "resolution_m"):
        assert key in summary
    assert summary["frames"] == 81 and summary["points"] > 5000
    assert 0 < summary["points_in_band"] < summary["points"]
    cloud = np.load(table_map / "cloud.npz")
    assert cloud["points_W"].shape == (summary["points"], 3)
    html = (table_map / "scan3d.html").read_text()
    assert "<html" in html.lower() and "meshcat" in html.lower() and "http://" not in html[:2000]
    grid = load_map(table_map / "map.yaml")
    # The table top (1.5 ± 0.4, 0 ± 0.6 after its 90° turn), 0.86-0.90 m high: in the band.
    xs, ys = grid.cell_centres()
    X, Y = np.meshgrid(xs, ys)
    top = (np.abs(X - 1.5) < 0.4) & (np.abs(Y) < 0.6)
    assert np.sum(grid.occupied() & top) >= 5
    check_diagram_svg(table_map, "height_band_projector", "scanner")


def test_a_pose_inside_an_obstacle_is_refused(tmp_path, capsys):
    code = main(["map", "--world", "arch_corridor", "--pose", "0.9,3.5,0", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 2 and "inside 'arch_gate::" in err and "Traceback" not in err


def test_an_unknown_world_is_refused(tmp_path, capsys):
    assert main(["map", "--world", "nowhere", "--pose", "0,0,0", "--out", str(tmp_path)]) == 2
    assert "world file not found: nowhere" in capsys.readouterr().err
