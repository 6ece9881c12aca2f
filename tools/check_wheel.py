"""The installed-wheel check of CI: the package as a user gets it, on every Python.

    python tools/check_wheel.py WHEEL [--python EXE ...] [--keep DIR]

For each CPython from 3.11 up that the machine has (the ``python3.N`` on PATH that run,
and pyenv's versions), or each ``--python`` given: a fresh virtual environment, the
wheel installed into it non-editable with its pinned dependencies, and then, from an
empty temporary folder far from the checkout, ``mssr --version``, ``mssr experiment
fig12 --out D``, ``mssr navigate --out D`` and ``mssr world from-map`` of a map it writes,
each of which must exit 0 and leave its ``summary.json``. The package must import from
the environment's site-packages, never from the checkout. Exit status 1 when any Python
fails, 2 when there is no Python to
check; one line per Python and step on stdout.
"""

import argparse
import concurrent.futures
import glob
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

MIN_VERSION = (3, 11)


def _describe(exe: str):
    """(version tuple, implementation, real path) of an interpreter, or None."""
    code = ("import sys, os; print(sys.implementation.name, *sys.version_info[:3], "
            "os.path.realpath(sys.executable))")
    try:
        out = subprocess.run([exe, "-c", code], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired):
        return None
    if out.returncode != 0:
        return None
    name, major, minor, micro, real = out.stdout.split(maxsplit=4)
    return (int(major), int(minor), int(micro)), name, real.strip()


def find_pythons() -> list[str]:
    """Every CPython >= 3.11 here, one per version, the newest patch release first."""
    candidates = [shutil.which(f"python3.{n}") for n in range(MIN_VERSION[1], 30)]
    root = os.environ.get("PYENV_ROOT", os.path.expanduser("~/.pyenv"))
    candidates += sorted(glob.glob(os.path.join(root, "versions", "3.*", "bin", "python3")))
    found = {}
    for exe in filter(None, candidates):
        described = _describe(exe)
        if described is None:
            continue
        version, name, real = described
        if name != "cpython" or version[:2] < MIN_VERSION:
            continue
        if version[:2] not in found or version > found[version[:2]][0]:
            found[version[:2]] = (version, real)
    return [real for _, (_, real) in sorted(found.items())]


def _run(step: str, argv: list[str], cwd: Path, log: Path, timeout: float, say) -> None:
    start = time.monotonic()
    with open(log, "ab") as f:
        f.write(f"\n$ {' '.join(argv)}\n".encode())
        f.flush()
        try:
            rc = subprocess.run(argv, cwd=cwd, stdout=f, stderr=subprocess.STDOUT,
                                timeout=timeout, env=_clean_env()).returncode
        except subprocess.TimeoutExpired:
            raise CheckFailed(f"{step}: no end after {timeout:g} s") from None
        except OSError as e:          # no such interpreter, not executable
            raise CheckFailed(f"{step}: cannot run {argv[0]}: {e.strerror}") from None
    if rc != 0:
        tail = log.read_text(errors="replace").strip().splitlines()[-1:] or [""]
        raise CheckFailed(f"{step}: exit status {rc}: {tail[0][:200]}")
    say(f"    {step}: ok ({time.monotonic() - start:.1f} s)")


def _clean_env() -> dict:
    """The environment without anything that would find the checkout's copy."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV", "PYTHONSTARTUP")}
    env["MPLBACKEND"] = "Agg"
    return env


class CheckFailed(Exception):
    pass


def wheel_version(wheel: Path) -> str:
    with zipfile.ZipFile(wheel) as z:
        meta = next(n for n in z.namelist() if n.endswith(".dist-info/METADATA"))
        for line in z.read(meta).decode().splitlines():
            if line.startswith("Version:"):
                return line.split(":", 1)[1].strip()
    raise CheckFailed(f"{wheel}: no version in its METADATA")


def check(python: str, wheel: Path, work: Path, say) -> None:
    venv, folder, log = work / "venv", work / "run", work / "log.txt"
    folder.mkdir(parents=True)
    _run("venv", [python, "-m", "venv", str(venv)], work, log, 300, say)
    bin_dir = venv / "bin"
    _run("pip install (non-editable)", [str(bin_dir / "python"), "-m", "pip", "install",
                                        "--quiet", str(wheel)], work, log, 900, say)
    where = subprocess.run(
        [str(bin_dir / "python"), "-c", "import mssr_drake; print(mssr_drake.__file__)"],
        cwd=folder, capture_output=True, text=True, env=_clean_env())
    if where.returncode != 0:
        last = (where.stderr.strip().splitlines() or [""])[-1]
        raise CheckFailed(f"import mssr_drake: exit status {where.returncode}: {last[:200]}")
    site = Path(where.stdout.strip()).resolve()
    if venv.resolve() not in site.parents:
        raise CheckFailed(f"import: mssr_drake came from {site}, not the fresh environment")
    version = subprocess.run([str(bin_dir / "mssr"), "--version"], cwd=folder,
                             capture_output=True, text=True, env=_clean_env()).stdout.split()
    if version[-1:] != [wheel_version(wheel)]:
        raise CheckFailed(f"mssr --version: printed {' '.join(version)!r}, "
                          f"the wheel is {wheel_version(wheel)}")
    say(f"    mssr --version: {' '.join(version)}")
    # a map_server map for `mssr world from-map`, made by the installed package
    _run("a floor plan's map", [str(bin_dir / "python"), "-c",
                                "from mssr_drake.map_world import sample_floor_plan as plan; "
                                "from mssr_drake.maps import save_image_map as save; "
                                "save(plan(8.0, 6.0, 0.1), 'plan', 0.1, (0.0, 0.0, 0.0))"],
         folder, log, 300, say)
    for name, argv in (("fig12", ["experiment", "fig12"]), ("navigate", ["navigate"]),
                       ("world", ["world", "from-map", "plan.yaml"])):
        out = folder / name
        _run(f"mssr {' '.join(argv)}", [str(bin_dir / "mssr"), *argv, "--out", name,
                                        "--quiet"], folder, log, 600, say)
        if not (out / "summary.json").is_file():
            raise CheckFailed(f"mssr {' '.join(argv)}: no {name}/summary.json")
        json.loads((out / "summary.json").read_text())


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("wheel", type=Path)
    parser.add_argument("--python", action="append", default=[],
                        help="an interpreter to check (default: every CPython >= 3.11 found)")
    parser.add_argument("--jobs", type=int, default=3,
                        help="how many Pythons are checked at once (default 3)")
    parser.add_argument("--keep", type=Path, default=None,
                        help="keep each Python's environment and results under this folder")
    args = parser.parse_args(argv)
    wheel = args.wheel.resolve()
    if not wheel.is_file():
        print(f"check_wheel: no wheel at {wheel}", file=sys.stderr)
        return 2
    pythons = args.python or find_pythons()
    if not pythons:
        print("check_wheel: no CPython >= 3.11 found", file=sys.stderr)
        return 2
    def one(python: str) -> tuple[str, list[str], bool]:
        lines = []
        described = _describe(python)
        label = ("Python " + ".".join(map(str, described[0]))) if described else python
        lines.append(f"{label} ({python}):" if described else f"{python} (does not run here):")
        base = args.keep or Path(tempfile.gettempdir())
        base.mkdir(parents=True, exist_ok=True)
        short = ".".join(map(str, described[0][:2])) if described else "unknown"
        work = Path(tempfile.mkdtemp(prefix=f"mssr-wheel-{short}-", dir=base))
        try:
            check(python, wheel, work, lines.append)
        except CheckFailed as e:
            lines.append(f"    FAILED: {e} (log: {work / 'log.txt'})")
            return label, lines, False
        if args.keep is None:
            shutil.rmtree(work, ignore_errors=True)
        return label, lines, True

    # The Pythons side by side (their installs wait on the disk as much as on the CPUs).
    with concurrent.futures.ThreadPoolExecutor(max(1, args.jobs)) as pool:
        results = list(pool.map(one, pythons))
    failed = []
    for label, lines, ok in results:
        print("\n".join(lines), flush=True)
        if not ok:
            failed.append(label)
    print(f"installed-wheel check: {len(pythons) - len(failed)} of {len(pythons)} Pythons passed"
          + (f"; failed: {', '.join(failed)}" if failed else ""))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
