"""mssr stability."""

import json

from drawings import check_diagram_svg
from mssr_drake.cli import main


def test_stability_command(tmp_path):
    code = main(["stability", "--out", str(tmp_path), "--initial-conditions", "1000"])
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert code == 0 and summary["verdict"]["stable"]
    assert summary["a_symbolic_proof"]["holds"] and summary["a_symbolic_proof"]["residual"] == "0"
    assert summary["d_convergence"]["initial_conditions"] >= 1000
    for png in summary["figures"]:
        assert (tmp_path / png).read_bytes().startswith(b"\x89PNG")
    assert summary["diagram"] == "diagram.svg"
    check_diagram_svg(tmp_path)
