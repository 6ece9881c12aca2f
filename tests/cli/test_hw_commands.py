"""``mssr hw probe`` against each device's emulator."""

import csv
import json

import pytest

from mssr_drake.cli import main
from mssr_drake.experiments.devices import make_emulator


@pytest.mark.parametrize("device", ["lms", "tilt", "base", "compass", "sonar", "camera"])
def test_probe_reads_each_device(device, tmp_path):
    with make_emulator(device) as emulator:
        code = main(["hw", "probe", device, "--port", emulator.path, "--count", "3",
                     "--timeout", "5", "--out", str(tmp_path)])
    assert code == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["readings"] == 3
    rows = list(csv.DictReader((tmp_path / "probe.csv").open()))
    assert len(rows) == 3 and "t" in rows[0]


def test_probe_of_a_silent_port_fails_clearly(tmp_path, capsys):
    with make_emulator("compass") as emulator:
        emulator.silent = True
        code = main(["hw", "probe", "compass", "--port", emulator.path, "--count", "2",
                     "--timeout", "0.3", "--out", str(tmp_path)])
    assert code == 1 and "0 of 2 readings" in capsys.readouterr().err
    assert json.loads((tmp_path / "summary.json").read_text())["readings"] == 0
