"""The ``mssr`` command.

    mssr experiment fig5|fig11|fig12|fig13 --out DIR   one of the paper's experiments
    mssr navigate [--world W --start x,y,θ --goal x,y,θ] --out DIR   scan, map, plan, drive
    mssr map --world W --pose x,y,θ --out DIR   one stationary 3D sweep into a navigation map
    mssr simulate --out DIR              one pose-control run of a scenario
    mssr stability --out DIR             the controller's stability analysis
    mssr montecarlo STUDY --runs N [--workers K | --dask ADDR] --out DIR
    mssr hw probe|run|replay|emulate ...   the real robot's serial devices

Scenario options, as Drake's hardware_sim takes them: ``--scenario-file F``
(default: the scenarios that ship with the package), ``--scenario-name NAME`` and
``--set 'YAML'`` (repeatable, applied in order). Every command writes its result
folder (``--out``), shows its progress on stderr (``--quiet``: none) and ends with a
short summary on stdout (``--json``: the whole summary.json instead). A user mistake
ends with a one-line message and exit status 2, never a traceback; a run that does
not reach its goal exits 1.
"""

import argparse
import sys

from mssr_drake.cli import experiments, hw, map, montecarlo, navigate, simulate, stability, world
from mssr_drake.cli.common import (
    UsageError,
    _current_out,
    _end_out,
    _join_negative_poses,
    _Parser,
    one_line,
)
from mssr_drake.cli.session import Terminated, _live_view, _stops_handled
from mssr_drake.errors import MssrError
from mssr_drake.results import INCOMPLETE

__all__ = ["INCOMPLETE", "UsageError", "main", "make_parser"]

#: The command groups, in the order ``mssr --help`` lists them; each adds its own parsers
#: (``add_parser(commands)``) and runs its own commands (``cli/<group>.py``; what they share
#: is ``cli/common.py``).
_COMMAND_GROUPS = (experiments, map, world, navigate, hw, montecarlo, simulate, stability)


def make_parser() -> argparse.ArgumentParser:
    import textwrap

    from mssr_drake import __version__

    # The module's docstring for a person: its commands and conventions, without the
    # reStructuredText quotes, and where every command is documented.
    body = __doc__.split("\n", 1)[1].replace("``", "").strip("\n")
    parser = _Parser(
        prog="mssr", formatter_class=argparse.RawDescriptionHelpFormatter,
        description=textwrap.fill(
            "The MSSR robot's navigation stack as a Drake diagram: the paper's experiments, "
            "runs in your own worlds and buildings, Monte Carlo studies, the real robot's "
            "serial devices.", 84),
        epilog=body + "\n\n" + textwrap.fill(
            "Each command's --help gives its options; every command is documented in "
            "docs/commands/ of the mssr-drake source (its README.md first).", 84))
    parser.add_argument("--version", action="version", version=f"mssr {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for group in _COMMAND_GROUPS:
        group.add_parser(commands)
    return parser


def main(argv=None) -> int:
    """``mssr``: runs the command ``argv`` (default: the process's) names and returns its
    exit status: 0, 1 for a run that misses its goal, 2 for a mistake (one line), 130 or
    143 for Ctrl-C or SIGTERM."""
    parser = make_parser()
    args = parser.parse_args(_join_negative_poses(list(sys.argv[1:] if argv is None else argv)))
    _current_out.clear()
    from mssr_drake.progress import show_progress

    completed = False
    with _stops_handled():
        try:
            with show_progress(not getattr(args, "quiet", False)), _live_view(args):
                code = args.run(args)
            completed = True
            return code
        except MssrError as e:           # every typed error of the package: one line
            print(f"mssr: error: {one_line(e)}", file=sys.stderr)
            return 2
        except OSError as e:  # a result file that cannot be written, a disk that is full
            what = f"{e.filename}: " if e.filename else "writing the results: "
            print(f"mssr: error: {one_line(what)}{one_line(e.strerror or e)}", file=sys.stderr)
            return 2
        except KeyboardInterrupt as e:
            terminated = isinstance(e, Terminated)
            kept = _end_out(completed=False)
            print(f"mssr: {'terminated' if terminated else 'interrupted'}"
                  + (f"; what was written is in {one_line(kept[0])}, marked unfinished "
                     f"({INCOMPLETE})"
                     if kept else ""), file=sys.stderr)
            return 143 if terminated else 130
        finally:
            _end_out(completed=completed)
