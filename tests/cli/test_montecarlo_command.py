"""mssr montecarlo: the command over the study engine (tests/analysis/test_montecarlo.py)."""

import csv
import json

import numpy as np
import pytest

from drawings import check_diagram_svg
from mssr_drake.analysis.montecarlo import (
    sample_seeds,
)
from mssr_drake.cli import main

SHORT = ["simulation_duration: 3.0"]


def test_montecarlo_command(tmp_path, capsys):
    code = main(["montecarlo", "ekf", "--runs", "2", "--workers", "2", "--seed", "5", "--quiet",
                 "--out", str(tmp_path), "--set", SHORT[0]])
    assert code == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["succeeded"] == 2 and summary["failures"] == []
    fused = summary["configs"]["odometry+compass+lrf+camera"]
    assert set(fused["rmse_position_m"]) == {"n", "mean", "std", "ci95"}
    assert "consistency" in summary
    rows = list(csv.DictReader((tmp_path / "samples.csv").open()))
    assert len(rows) == 2 * 4 and {r["seed"] for r in rows} == {str(s) for s in sample_seeds(5, 2)}
    for png in summary["figures"]:
        assert (tmp_path / png).read_bytes().startswith(b"\x89PNG")
    names = check_diagram_svg(tmp_path, "ekf")          # a sample's: fig. 11's four EKFs
    assert sum(name.startswith("ekf") for name in names) == 4
    nees = list(csv.DictReader((tmp_path / "nees.csv").open()))
    t = np.array([float(r["t"]) for r in nees])
    assert len(nees) == summary["consistency"]["time_steps"] and np.all(np.diff(t) > 0)
    out = capsys.readouterr().out.splitlines()      # the short summary, not the JSON
    assert out[0].startswith("montecarlo ekf: 2 of 2 samples ran (0 failed)")
    assert out[-1].startswith(f"results in {tmp_path}")


def test_dask_address_that_does_not_answer(tmp_path, capsys):
    pytest.importorskip("distributed")
    code = main(["montecarlo", "ekf", "--runs", "1", "--dask", "tcp://127.0.0.1:9", "--quiet",
                 "--out", str(tmp_path)])
    assert code == 2 and "cannot connect" in capsys.readouterr().err


def test_montecarlo_navigation_in_a_world(tmp_path, capsys):
    out = tmp_path / "mc"
    assert main(["montecarlo", "navigation", "--world", "lab", "--runs", "1", "--workers", "1",
                 "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["succeeded"] == 1
    (record,) = [json.loads(line) for line in (out / "samples.jsonl").read_text().splitlines()
                 if line.strip() and "metrics" in line]
    m = record["metrics"]["navigation"]
    assert m["path_exists"] and m["straight_m"] >= 5.0 and "start_x" in m
    assert "study_pairs: true" in (out / "scenario.yaml").read_text()
    assert main(["montecarlo", "ekf", "--world", "lab", "--out", str(tmp_path / "e")]) == 2
    assert main(["montecarlo", "navigation", "--resume", str(out), "--world", "lab"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert "--world is for the navigation and localization studies" in err[-2] \
        and "--world" in err[-1]
