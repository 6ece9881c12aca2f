"""What the commands share: their common options and argparse types, the one-line
refusal of a mistake (:class:`UsageError`, :class:`_Parser`), the result folders of the
command running now, and the short summary a command ends with (:func:`_report`, with the
formatting helpers of its lines)."""

import argparse
import json
import math
import sys
from pathlib import Path

from mssr_drake.errors import MssrError
from mssr_drake.inputs import shortened
from mssr_drake.results import INCOMPLETE
from mssr_drake.scenario import DEFAULT_SCENARIO_FILE, DEFAULT_SCENARIO_NAME


class UsageError(MssrError, ValueError):
    """A command-line mistake that is not a scenario's."""


def one_line(text) -> str:
    """``text`` as one line of stderr: a newline, a carriage return or any other control
    character in it (a path's, a port's) written as its escape, so no second line — one a
    name could forge — gets in."""
    return "".join(c if c.isprintable() or c == "\t" else repr(c)[1:-1] for c in str(text))


class _Parser(argparse.ArgumentParser):
    """argparse, with its refusals in one line (the usage is one ``--help`` away)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {one_line(message)} (see {self.prog} --help)\n")


# --- the options several commands take --------------------------------------------------

def _add_scenario_options(parser, *, with_name=True, default_name=DEFAULT_SCENARIO_NAME):
    parser.add_argument("--scenario-file", type=Path, default=None,
                        help="YAML file of named scenarios (default: the package's own, "
                             f"{DEFAULT_SCENARIO_FILE.name})")
    if with_name:
        parser.add_argument("--scenario-name", default=None,
                            help=f"the scenario to run (default: {default_name})")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="YAML",
                        help="YAML that overrides scenario keys, "
                             "e.g. --set 'controller: {k_v: 0.4}'")


def _add_out(parser):
    parser.add_argument("--out", type=Path, required=True, help="the result folder")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace the results of an earlier run in --out")
    _add_output_options(parser)


def _add_map_options(parser):
    parser.add_argument("--map", type=Path, default=None, metavar="MAP.yaml",
                        help="the building's map (map_server YAML and image): the robot "
                             "localizes on it by the laser and plans on it from the start")
    parser.add_argument("--localize", choices=("tracking", "global"), default=None,
                        help="tracking (default): the estimate starts at the start pose; "
                             "global: the robot is not told where it is and finds itself on "
                             "--map")


def _add_bag(parser, what: str = "the run") -> None:
    parser.add_argument("--bag", action="store_true",
                        help=f"also write {what} as a rosbag2 bag, OUT/run/ (MCAP: "
                             "OUT/run/run.mcap; docs/rosbag.md; needs the ros extra)")


def _add_meshcat(parser):
    parser.add_argument("--meshcat", action="store_true",
                        help="watch the run live in Meshcat (a browser, on 127.0.0.1 only; its "
                             "URL is printed; the view closes when the command ends); the "
                             "simulation then keeps pace with real time")
    parser.add_argument("--meshcat-port", type=_port, default=None, metavar="PORT",
                        help="Meshcat's port, 1024-65535 (implies --meshcat; default: the first "
                             "free one from 7000)")


def _add_output_options(parser):
    parser.add_argument("--quiet", action="store_true", help="no progress on stderr")
    parser.add_argument("--json", action="store_true",
                        help="print the whole summary.json instead of the short summary")


# --- the argparse types -----------------------------------------------------------------

def _add_people(parser) -> None:
    from mssr_drake.scenario import MAX_PEOPLE

    parser.add_argument("--people", type=_int_at_least(0, MAX_PEOPLE), default=None,
                        metavar="N",
                        help="N people walking in the world between random free points "
                             "(docs/people.md; the map then forgets what walked away, and a "
                             "way a person blocks is waited for)")


def _int_at_least(low: int, high: int | None = None):
    """An argparse type: a whole number, ``low`` or more (and ``high`` at most, if given)."""
    def parse(text: str) -> int:
        shown = shortened(text, 30)
        try:
            value = int(text) if len(text) <= 30 else None
        except ValueError:
            value = None
        if value is None:
            if text.strip().lstrip("+-").isdigit():
                raise argparse.ArgumentTypeError(
                    f"must be at most {high if high is not None else 10 ** 30}, not {shown}")
            raise argparse.ArgumentTypeError(f"expected a whole number, got {shown!r}")
        if value < low:
            raise argparse.ArgumentTypeError(f"must be at least {low}, not {value}")
        if high is not None and value > high:
            raise argparse.ArgumentTypeError(f"must be at most {high}, not {value}")
        return value
    return parse


_nonnegative_int = _int_at_least(0)
_positive_int = _int_at_least(1)


def _bounded_int(high: int):
    """An argparse type: a whole number in 1 … ``high``."""
    return _int_at_least(1, high)


def _port(text: str) -> int:
    value = _positive_int(text)
    if not 1024 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"a port from 1024 to 65535, not {value}")
    return value


def _float_in(what: str, accepts, refusal: str):
    """An argparse type: a finite number (``what``, as the message names it) that
    ``accepts(value)``; else "must be ``refusal``, not <text>"."""
    def parse(text: str) -> float:
        shown = shortened(text, 30)
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {shown!r}") from None
        if not (math.isfinite(value) and accepts(value)):
            raise argparse.ArgumentTypeError(f"must be {refusal}, not {shown}")
        return value
    return parse


#: A duration [s]: 0 or more.
_seconds = _float_in("seconds", lambda v: v >= 0, "a finite number of seconds >= 0")
#: A length [m] above 0, at most 100.
_metres = _float_in("metres", lambda v: 0 < v <= 100, "above 0 and at most 100 m")
#: A share within 0 … 1.
_share = _float_in("a share within 0 … 1", lambda v: 0 <= v <= 1, "within 0 … 1")


def _baud(text: str) -> int:
    from mssr_drake.scenario import BAUD_RATES

    value = _positive_int(text)
    if value not in BAUD_RATES:
        raise argparse.ArgumentTypeError(
            f"{value} is not a serial rate (one of {', '.join(map(str, BAUD_RATES))})")
    return value


def _pose(text: str):
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected x,y,theta_deg, got {text!r}") from None
    if len(values) != 3:
        raise argparse.ArgumentTypeError(f"expected three numbers x,y,theta_deg, got {text!r}")
    if not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"expected three finite numbers, got {text!r}")
    return values


_POSE_OPTIONS = ("--pose", "--start", "--goal")


def _join_negative_poses(argv: list[str]) -> list[str]:
    """``--pose -1,2,0`` would read as an unknown option: pass it as ``--pose=-1,2,0``."""
    out, i = [], 0
    while i < len(argv):
        if argv[i] in _POSE_OPTIONS and i + 1 < len(argv) and argv[i + 1][:1] == "-" \
                and "," in argv[i + 1]:
            out.append(f"{argv[i]}={argv[i + 1]}")
            i += 2
            continue
        out.append(argv[i])
        i += 1
    return out


# --- the result folders of the command running now --------------------------------------

#: The result folders of the command running now (see :func:`mssr_drake.cli.main`).
_current_out: list = []


def _prepare_out(out: Path, overwrite: bool = False) -> Path:
    """Opens the result folder up front, so a bad --out fails before the run, not after
    (:class:`~mssr_drake.results.ResultFolder`: another run's results are replaced only
    with ``overwrite``, and only once this run has written something)."""
    from mssr_drake.results import ResultFolder

    folder = ResultFolder(out, overwrite=overwrite, command=" ".join(sys.argv))
    folder.open()
    _current_out.append(folder)
    return out


def _resume_out(out: Path) -> Path:
    """The folder of an unfinished study, marked running again (its samples stay)."""
    from mssr_drake.results import ResultFolder

    summary = out / "summary.json"
    if out.is_dir() and summary.is_file() and not (out / INCOMPLETE).exists():
        try:
            done = not json.loads(summary.read_text()).get("interrupted", False)
        except ValueError:
            done = False
        if done:
            raise UsageError(f"--resume {out}: the study there is complete (nothing to resume)")
    folder = ResultFolder(out, command=" ".join(sys.argv))
    folder.resume()
    _current_out.append(folder)
    return out


def _end_out(*, completed: bool) -> list[Path]:
    """The run's last step for each folder (:meth:`~mssr_drake.results.ResultFolder.close`);
    returns the folders left marked unfinished."""
    unfinished = [folder.path for folder in _current_out if folder.close(completed=completed)]
    _current_out.clear()
    return unfinished


# --- the short summary ------------------------------------------------------------------

def _report(args, summary: dict, lines: list[str]) -> None:
    """The end of a command: its short summary (``lines``) and where its files are, or
    with ``--json`` the whole summary."""
    if getattr(args, "json", False):
        print(json.dumps(summary, indent=2))
        return
    for line in lines:
        print(line)
    folder = next((f for f in _current_out if f.path == args.out), None)
    files = [name for name in (folder.written() if folder is not None
                               else sorted(p.name for p in args.out.iterdir())
                               if args.out.is_dir() else [])
             if not name.startswith(".")]
    shown = ", ".join(files[:8]) + (f" and {len(files) - 8} more" if len(files) > 8 else "")
    print(f"results in {args.out}{': ' + shown if shown else ''}")


def _num(value, fmt: str, unit: str = "") -> str:
    """A number of a summary for a person (``-`` where there is none)."""
    if value is None or (isinstance(value, float) and value != value):
        return "-"
    return f"{value:{fmt}}{unit}"


def _count(n, noun: str, plural: str | None = None) -> str:
    """``n`` of ``noun`` for a person: "1 replan", "2 replans", "0 collisions"."""
    n = int(n or 0)
    return f"{n} {noun if n == 1 else (plural or noun + 's')}"


def _pose_text(pose) -> str:
    x, y, theta = (pose["x"], pose["y"], pose["theta_deg"]) if isinstance(pose, dict) else pose
    return f"({x:g}, {y:g}, {theta:g}°)"
