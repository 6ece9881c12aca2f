"""A result folder holds one run: reused only with --overwrite, never another's files,
and a run stopped by Ctrl-C or SIGTERM leaves its folder marked unfinished, with no
temporary file in it."""

import signal
import subprocess
import sys
import time

import pytest

from mssr_drake.cli import INCOMPLETE, main


def as_from_a_terminal():
    """In the child: Ctrl-C as a terminal delivers it (a shell's background job, as a CI runner
    may start this suite, has SIGINT ignored, and Python then keeps it ignored)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_a_folder_with_another_run_is_refused_unless_overwrite(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["simulate", "--out", str(out), "--quiet"]) == 0
    assert not (out / INCOMPLETE).exists() and (out / "summary.json").is_file()
    (out / "stale.csv").write_text("from before\n")
    capsys.readouterr()
    assert main(["simulate", "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "holds another run's results" in err and "--overwrite" in err
    assert main(["simulate", "--out", str(out), "--quiet", "--overwrite"]) == 0
    # the user's own file stays (only what the run wrote is replaced), and is not called
    # one of the results
    assert (out / "stale.csv").read_text() == "from before\n"
    assert (out / "summary.json").is_file()
    assert "stale.csv" not in capsys.readouterr().out


def test_a_folder_of_other_files_is_never_emptied(tmp_path, capsys):
    (tmp_path / "thesis.tex").write_text("mine")
    assert main(["simulate", "--out", str(tmp_path), "--quiet", "--overwrite"]) == 2
    assert "not an mssr result" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["thesis.tex"]


@pytest.mark.parametrize("signum,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_stopped_run_leaves_its_folder_marked_unfinished(tmp_path, signum, code):
    out = tmp_path / "fig13"
    child = subprocess.Popen([sys.executable, "-m", "mssr_drake.cli", "experiment", "fig13",
                              "--out", str(out), "--quiet"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                             preexec_fn=as_from_a_terminal)
    deadline = time.monotonic() + 120
    while not (out / "arch" / "trajectory.png").exists():     # the first run is written
        assert child.poll() is None and time.monotonic() < deadline
        time.sleep(0.05)
    child.send_signal(signum)
    _, err = child.communicate(timeout=60)
    assert child.returncode == code, err
    assert f"marked unfinished ({INCOMPLETE})" in err and "Traceback" not in err
    assert (out / INCOMPLETE).is_file() and not (out / "summary.json").exists()
    assert not list(out.rglob("*.tmp"))                       # no half-written file
    assert main(["experiment", "fig13", "--out", str(out), "--quiet"]) == 2   # refused
