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


def test_probe_of_a_compass_counts_what_no_compass_can_give_not_as_readings():
    """The probe's checks are the hardware station's: a 400° heading or a 95° pitch is no
    reading (counted in ``implausible``), an alarm's reading neither."""
    from mssr_drake.hw.hmr3000.driver import PROBE
    from mssr_drake.hw.hmr3000.protocol import encode_sentence

    class Link:                         # a compass that sends these lines, then nothing
        read_time = 0.0

        def __init__(self, data):
            self.data = data

        def read_available(self):
            data, self.data = self.data, b""
            return data

        def write(self, data):
            return True

    lines = b"".join(encode_sentence(["PTNTHPR", *fields]) for fields in (
        ("400.0", "N", "5.0", "N", "1.0", "N"), ("10.0", "N", "95.0", "N", "1.0", "N"),
        ("20.0", "N", "5.0", "N", "1.0", "N"), ("", "L", "5.0", "N", "1.0", "N")))
    session = PROBE.open(Link(lines), lambda: 0.0)
    rows = session.poll()
    assert [r["heading_deg"] for r in rows] == [20.0]
    summary = session.summary()
    assert summary["implausible"] == 2 and summary["alarms"] == 1


def test_probe_of_a_port_that_echoes_says_so_in_one_line(tmp_path, capsys):
    code = main(["hw", "probe", "sonar", "--port", "loop://", "--count", "2",
                 "--timeout", "0.5", "--out", str(tmp_path), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and len(err) == 1 and "sends back what it is sent" in err[0], err
    assert json.loads((tmp_path / "summary.json").read_text())["echoes"] >= 1
