"""Fig. 5: the gate's crossbar is in the 3D scan's map, not in the 2D one."""

import json

from mssr_drake.cli import main


def test_fig5_crossbar(tmp_path):
    assert main(["experiment", "fig5", "--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["crossbar_cells_occupied_3d"] >= 10
    assert summary["crossbar_cells_occupied_2d"] == 0
    assert summary["post_cells_occupied_2d"] >= 1   # the 2D scan sees only the posts
    for png in summary["figures"]:
        assert (tmp_path / png).read_bytes().startswith(b"\x89PNG")
