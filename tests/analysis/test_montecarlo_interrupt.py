"""Interrupting a study keeps what is done: Ctrl-C (SIGINT to the process group) or
SIGTERM stops ``mssr montecarlo`` within moments, its workers gone, the finished samples
written with ``"interrupted": true``; ``--resume DIR`` runs the missing samples only and
gives the files of an uninterrupted run. On a process pool and on a Dask LocalCluster."""

import csv
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from children import as_from_a_terminal
from mssr_drake.analysis.montecarlo import RecordLog, StudyInterrupted, run_study
from mssr_drake.cli import INCOMPLETE, main
from mssr_drake.experiments.studies import STUDIES
from mssr_drake.scenario import load_scenario

SHORT = "simulation_duration: 8.0"          # (a shorter run per sample: the test's time)
STUDY = ["montecarlo", "noise", "--runs", "4", "--seed", "3", "--quiet", "--set", SHORT]
TIMING = {"wall_time_s", "samples_per_second", "workers", "backend"}


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    out = tmp_path_factory.mktemp("whole") / "study"
    assert main(STUDY + ["--workers", "2", "--out", str(out)]) == 0
    return out


def _session_processes(sid: int) -> list[int]:
    found = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open(f"/proc/{pid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[3]) == sid:                 # the 6th field: the session id
            found.append(int(pid))
    return found


def _same_study(a, b):
    assert (a / "samples.csv").read_bytes() == (b / "samples.csv").read_bytes()
    sa, sb = (json.loads((d / "summary.json").read_text()) for d in (a, b))
    assert {k: v for k, v in sa.items() if k not in TIMING} == \
        {k: v for k, v in sb.items() if k not in TIMING}


@pytest.mark.parametrize("signum,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_stopped_study_keeps_its_samples_and_resumes(tmp_path, uninterrupted, signum, code):
    out = tmp_path / "study"
    child = subprocess.Popen([sys.executable, "-m", "mssr_drake.cli", *STUDY, "--workers", "2",
                              "--out", str(out)], stdout=subprocess.DEVNULL,
                             stderr=subprocess.PIPE, text=True, start_new_session=True,
                             preexec_fn=as_from_a_terminal)
    log = out / RecordLog.NAME
    deadline = time.monotonic() + 120
    while not (log.exists() and len(log.read_text().splitlines()) >= 2):   # one sample done
        assert child.poll() is None and time.monotonic() < deadline
        time.sleep(0.05)
    stopped = time.monotonic()
    os.killpg(child.pid, signum)                    # as a terminal's Ctrl-C reaches the group
    _, err = child.communicate(timeout=60)
    took = time.monotonic() - stopped
    assert child.returncode == code, err
    assert took < 5.0, f"stopped after {took:.1f} s"   # (measured 0.6 s: the goal is 2 s)
    assert "--resume" in err and "Traceback" not in err
    deadline = time.monotonic() + 5
    while _session_processes(child.pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert _session_processes(child.pid) == []       # no worker left running
    summary = json.loads((out / "summary.json").read_text())
    _, done = RecordLog.read(out)
    assert summary["interrupted"] is True and 1 <= summary["samples_done"] == len(done) < 4
    rows = list(csv.DictReader((out / "samples.csv").open()))
    assert {int(r["index"]) for r in rows} == {r["index"] for r in done}
    assert (out / INCOMPLETE).exists()
    if signum == signal.SIGTERM:
        return                                     # (resuming is the same after either)
    # Resumed: only the missing samples run, and the files are the uninterrupted run's.
    assert main(["montecarlo", "noise", "--resume", str(out), "--workers", "2", "--quiet"]) == 0
    assert not (out / INCOMPLETE).exists()
    _same_study(out, uninterrupted)
    assert main(["montecarlo", "noise", "--resume", str(out), "--quiet"]) == 2   # complete


class _StopAfter:
    """An on_record that raises KeyboardInterrupt (as Ctrl-C would) after ``n`` records."""

    def __init__(self, n):
        self.n, self.seen = n, []

    def __call__(self, record):
        self.seen.append(record)
        if len(self.seen) >= self.n:
            raise KeyboardInterrupt


def _interrupt_and_resume(make_executor):
    study = STUDIES["noise"]
    scenario = load_scenario(scenario_name="montecarlo_noise", scenario_text=[SHORT])
    with make_executor() as executor:
        with pytest.raises(StudyInterrupted) as stopped:
            run_study(study.sample, scenario, runs=4, seed=3, executor=executor,
                      progress=False, on_record=_StopAfter(1))
    done = stopped.value.records
    assert 1 <= len(done) < 4 and isinstance(stopped.value.cause, KeyboardInterrupt)
    ran = []
    with make_executor() as executor:
        records = run_study(study.sample, scenario, runs=4, seed=3, executor=executor,
                            progress=False, done=done, on_record=ran.append)
    assert sorted(r["index"] for r in ran) == sorted(set(range(4)) - {r["index"] for r in done})
    return records


def test_the_engine_stops_and_resumes_on_a_dask_cluster(uninterrupted):
    distributed = pytest.importorskip("distributed")
    # (The process pool's interrupt and resume: the command's test above.)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        with distributed.Client(cluster) as client:
            # (impure: a resumed sample is a new task, not the cancelled one of the same key)
            records = _interrupt_and_resume(lambda: client.get_executor(pure=False))
    _, whole = RecordLog.read(uninterrupted)
    assert [(r["seed"], r["metrics"]) for r in records] == \
        [(r["seed"], r["metrics"]) for r in whole]


# --- no code from the network unless the user chose it


def test_a_remote_plain_tcp_scheduler_is_refused_before_anything_connects(tmp_path, capsys):
    start = time.monotonic()
    # (10.255.255.1 answers nothing: a connection attempt would wait out its time-out)
    code = main(STUDY + ["--dask", "tcp://10.255.255.1:8786", "--out", str(tmp_path / "a")])
    assert code == 2 and time.monotonic() - start < 2.0
    err = capsys.readouterr().err
    assert "can run any code on this machine" in err and "--dask-insecure" in err
    assert main(STUDY + ["--dask", "tls://127.0.0.1:8786", "--out", str(tmp_path / "b")]) == 2
    assert "needs --dask-security" in capsys.readouterr().err
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_a_tls_scheduler_with_the_certificates_of_a_security_file(tmp_path, capsys):
    distributed = pytest.importorskip("distributed")
    key, cert = tmp_path / "key.pem", tmp_path / "cert.pem"
    subprocess.run(["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "1",
                    "-subj", "/CN=localhost", "-addext", "subjectAltName=IP:127.0.0.1",
                    "-keyout", str(key), "-out", str(cert)], check=True, capture_output=True)
    files = {"tls_ca_file": str(cert), "tls_scheduler_cert": str(cert),
             "tls_scheduler_key": str(key), "tls_worker_cert": str(cert),
             "tls_worker_key": str(key), "tls_client_cert": str(cert), "tls_client_key": str(key)}
    security = distributed.Security(**files, require_encryption=True)
    (tmp_path / "security.yaml").write_text(
        "tls_ca_file: cert.pem\ntls_client_cert: cert.pem\ntls_client_key: key.pem\n")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  protocol="tls://", host="127.0.0.1", security=security,
                                  dashboard_address=None) as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tls://")
        study = ["montecarlo", "noise", "--runs", "1", "--quiet", "--set", SHORT,
                 "--dask", address]
        assert main(study + ["--out", str(tmp_path / "refused")]) == 2     # no certificates
        assert main(study + ["--dask-security", str(tmp_path / "security.yaml"),
                             "--out", str(tmp_path / "ran")]) == 0
    summary = json.loads((tmp_path / "ran" / "summary.json").read_text())
    assert summary["succeeded"] == 1 and summary["backend"] == f"dask {address}"


@pytest.mark.parametrize("signum", [signal.SIGKILL, signal.SIGHUP])
def test_a_study_whose_parent_is_killed_alone_leaves_no_worker(tmp_path, signum):
    # the parent alone killed (not its group, as a terminal's Ctrl-C is): it cannot stop its
    # workers, which notice they have another parent and exit (they ran on for minutes)
    out = tmp_path / "study"
    child = subprocess.Popen([sys.executable, "-m", "mssr_drake.cli", *STUDY, "--workers", "2",
                              "--out", str(out)], stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL, start_new_session=True,
                             preexec_fn=as_from_a_terminal)
    deadline = time.monotonic() + 120
    while len(_session_processes(child.pid)) < 3:          # the parent and its workers
        assert child.poll() is None and time.monotonic() < deadline
        time.sleep(0.05)
    time.sleep(1.0)                                       # (the workers set up)
    os.kill(child.pid, signum)
    child.wait(timeout=30)
    deadline = time.monotonic() + 10
    while _session_processes(child.pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert _session_processes(child.pid) == []            # no worker, no resource tracker
