"""A result folder holds one run: reused only with --overwrite, never another's files,
and a run stopped by Ctrl-C or SIGTERM leaves its folder marked unfinished, with no
temporary file in it."""

import json
import signal
import subprocess
import sys
import time

import pytest

from children import as_from_a_terminal
from mssr_drake.cli import INCOMPLETE, main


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


#: For every command that takes --out, a mistake it finds only once it has opened the
#: folder (a misspelt world, a goal outside it, a key that is not one).
MISTAKES = {
    "fig12": ["experiment", "fig12", "--set", "no_such_key: 1"],
    "fig11": ["experiment", "fig11", "--set", "no_such_key: 1"],
    "fig13": ["experiment", "fig13", "--set", "no_such_key: 1"],
    "fig5": ["experiment", "fig5", "--set", "no_such_key: 1"],
    "navigate world": ["navigate", "--world", "no_such_world.sdf"],
    "navigate goal": ["navigate", "--goal", "400,0,0"],
    "navigate people": ["navigate", "--set",
                        "people: {routes: [{waypoints: [{x: 100, y: 100}]}]}"],
    "montecarlo people": ["montecarlo", "ekf", "--runs", "2", "--people", "3"],
    "map": ["map", "--world", "no_such_world.sdf", "--pose", "0,0,0"],
    "world from-map": ["world", "from-map", "no_such_map.yaml"],
    "hw probe": ["hw", "probe", "compass", "--port", "/dev/no_such_port", "--count", "1"],
    "hw run": ["hw", "run", "--set", "no_such_key: 1"],
    "hw replay": ["hw", "replay", "no_such_recording.mssrrec"],
    "montecarlo": ["montecarlo", "navigation", "--runs", "2", "--world", "no_such_world.sdf"],
    "simulate": ["simulate", "--set", "no_such_key: 1"],
    "stability": ["stability", "--set", "no_such_key: 1"],
}


def _old_run(folder):
    """A finished run's folder (its manifest naming its files) with a file of the user's."""
    folder.mkdir()
    (folder / "summary.json").write_text('{"old": true}\n')
    (folder / "figure.png").write_bytes(b"\x89PNG old")
    (folder / "logs").mkdir()
    (folder / "logs" / "log.csv").write_text("t\n0\n")
    (folder / ".mssr-manifest").write_text('{"files": ["figure.png", "logs", "summary.json"]}')
    (folder / "notes.txt").write_text("the user's own\n")


def _snapshot(folder):
    return {str(p.relative_to(folder)): (p.read_bytes() if p.is_file() else None)
            for p in sorted(folder.rglob("*"))}


@pytest.mark.parametrize("command", sorted(MISTAKES))
def test_a_mistake_after_overwrite_leaves_the_folder_as_it_was(tmp_path, capsys, command):
    out = tmp_path / "run"
    _old_run(out)
    before = _snapshot(out)
    assert main([*MISTAKES[command], "--out", str(out), "--overwrite", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("mssr: error:") and err.count("\n") == 1 and "Traceback" not in err
    assert _snapshot(out) == before


def test_results_without_a_manifest_are_not_guessed_at(tmp_path, capsys):
    # an older mssr's results: which of the files are the run's is not known
    out = tmp_path / "run"
    _old_run(out)
    (out / ".mssr-manifest").unlink()
    before = _snapshot(out)
    assert main(["simulate", "--out", str(out), "--overwrite", "--quiet"]) == 2
    assert "without a manifest" in capsys.readouterr().err
    assert _snapshot(out) == before


def test_overwrite_replaces_the_old_runs_files_and_keeps_the_users(tmp_path):
    out = tmp_path / "run"
    _old_run(out)
    assert main(["simulate", "--out", str(out), "--overwrite", "--quiet"]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert "figure.png" not in names and "logs" not in names and "notes.txt" in names
    assert (out / "notes.txt").read_text() == "the user's own\n"
    assert '"old"' not in (out / "summary.json").read_text()
    assert not (out / ".mssr-previous").exists() and not (out / INCOMPLETE).exists()
    manifest = json.loads((out / ".mssr-manifest").read_text())["files"]
    assert "summary.json" in manifest and "notes.txt" not in manifest


def test_a_full_disk_leaves_no_folder_and_says_so_in_one_line(tmp_path, capsys, monkeypatch):
    import errno

    from mssr_drake import results

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(results, "write_json", full)
    out = tmp_path / "run"
    code = main(["navigate", "--world", "lab", "--goal=1,1,0", "--set", "simulation_duration: 0.3",
                 "--out", str(out), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "No space left on device" in err[0], err
    assert str(out) in err[0] and not out.exists()
