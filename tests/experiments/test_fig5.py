"""Fig. 5: the gate's crossbar is in the 3D scan's map, not in the 2D one."""

import json

from drawings import check_diagram_svg


def test_fig5_crossbar(experiment):
    out, code = experiment("fig5")
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["crossbar_cells_occupied_3d"] >= 10
    assert summary["crossbar_cells_occupied_2d"] == 0
    assert summary["post_cells_occupied_2d"] >= 1   # the 2D scan sees only the posts
    for png in summary["figures"]:
        assert (out / png).read_bytes().startswith(b"\x89PNG")
    check_diagram_svg(out, "height_band_projector", "scanner")
