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
import contextlib
import json
import math
import os
import signal
import sys
import time
from pathlib import Path

from mssr_drake.errors import MssrError
from mssr_drake.results import INCOMPLETE
from mssr_drake.scenario import DEFAULT_SCENARIO_FILE, DEFAULT_SCENARIO_NAME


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


def _add_meshcat(parser):
    parser.add_argument("--meshcat", action="store_true",
                        help="watch the run live in Meshcat (a browser, on 127.0.0.1 only; its "
                             "URL is printed; the view closes when the command ends); the "
                             "simulation then keeps pace with real time")
    parser.add_argument("--meshcat-port", type=_port, default=None, metavar="PORT",
                        help="Meshcat's port, 1024-65535 (implies --meshcat; default: the first "
                             "free one from 7000)")


def _port(text: str) -> int:
    value = _positive_int(text)
    if not 1024 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"a port from 1024 to 65535, not {value}")
    return value


def _add_output_options(parser):
    parser.add_argument("--quiet", action="store_true", help="no progress on stderr")
    parser.add_argument("--json", action="store_true",
                        help="print the whole summary.json instead of the short summary")


class UsageError(MssrError, ValueError):
    """A command-line mistake that is not a scenario's."""


class _Parser(argparse.ArgumentParser):
    """argparse, with its refusals in one line (the usage is one ``--help`` away)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


#: The result folders of the command running now (see :func:`main`).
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


def _end_out(*, completed: bool) -> list[Path]:
    """The run's last step for each folder (:meth:`~mssr_drake.results.ResultFolder.close`);
    returns the folders left marked unfinished."""
    unfinished = [folder.path for folder in _current_out if folder.close(completed=completed)]
    _current_out.clear()
    return unfinished


def _int_at_least(low: int):
    """An argparse type: a whole number, ``low`` or more."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be at least {low}, not {value}")
        return value
    return parse


_nonnegative_int = _int_at_least(0)
_positive_int = _int_at_least(1)


def _seconds(text: str) -> float:
    """A duration [s]: a finite number, 0 or more."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds, got {text!r}") from None
    if not (value >= 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"must be a finite number of seconds >= 0, not {text}")
    return value


def _baud(text: str) -> int:
    from mssr_drake.scenario import BAUD_RATES

    value = _positive_int(text)
    if value not in BAUD_RATES:
        raise argparse.ArgumentTypeError(
            f"{value} is not a serial rate (one of {', '.join(map(str, BAUD_RATES))})")
    return value


def _bounded_int(high: int):
    def parse(text: str) -> int:
        value = _positive_int(text)
        if value > high:
            raise argparse.ArgumentTypeError(f"must be at most {high}, not {value}")
        return value
    return parse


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


def _pose_control_line(run: dict) -> str:
    """One pose-control run (a fig. 12 run, mssr simulate) for a person."""
    if run["reached_goal"]:
        verdict = f"reached the goal in {_num(run['time_to_goal_s'], '.1f', ' s')}"
    else:
        verdict = "did NOT reach the goal"
    return (f"{verdict}, final error "
            f"{_num(1000 * run['final_position_error_m'], '.2f', ' mm')} / "
            f"{_num(run['final_heading_error_deg'], '.2f', '°')}, V "
            f"{'non-increasing' if run['lyapunov_nonincreasing'] else 'INCREASED'}")


def _navigation_line(run: dict) -> str:
    verdict = ("reached the goal in" if run["reached_goal"] else
               "did NOT reach the goal; stopped after")
    line = (f"{verdict} {_num(run.get('time_s'), '.1f', ' s')}: path "
            f"{_num(run.get('path_length_m'), '.2f', ' m')} (first plan "
            f"{_num(run.get('planned_length_m'), '.2f', ' m')}), "
            f"{_count(run.get('replans'), 'replan')}, "
            f"{_count(run.get('collisions'), 'collision')}, min clearance "
            f"{_num(run.get('min_clearance_m'), '.3f', ' m')}")
    if run.get("min_clearance_geometry"):
        line += f" ({run['min_clearance_geometry']})"
    if not run["reached_goal"] and run.get("message"):
        line += f"; the planner: {run['message']}"
    elif not run["reached_goal"] and run.get("failure"):
        line += f"; {run['failure']}"
    return line


def _cmd_fig12(args) -> int:
    from mssr_drake.experiments.pose_control import run_fig12

    _prepare_out(args.out, args.overwrite)
    summary = run_fig12(args.out, scenario_file=args.scenario_file, overrides=args.overrides)
    reached = sum(r["reached_goal"] for r in summary["runs"])
    lines = [f"fig. 12 (Lyapunov pose control): {reached} of {len(summary['runs'])} runs "
             "reached the goal"]
    lines += [f"  {r['name']}: to {_pose_text(r['goal'])}: {_pose_control_line(r)}"
              for r in summary["runs"]]
    _report(args, summary, lines)
    return 0 if summary["all_reached_goal"] else 1


def _cmd_fig5(args) -> int:
    from mssr_drake.experiments.mapping import run_fig5

    _prepare_out(args.out, args.overwrite)
    summary = run_fig5(args.out, scenario_file=args.scenario_file, overrides=args.overrides)
    ok = summary["crossbar_cells_occupied_3d"] > 0 and summary["crossbar_cells_occupied_2d"] == 0
    _report(args, {k: v for k, v in summary.items() if not k.startswith("map_")}, [
        "fig. 4-5 (the 3D sweep and its height band): the arch's crossbar, above a 2D scan's "
        f"plane, is {'seen' if ok else 'NOT told apart'}",
        f"  crossbar cells occupied: {summary['crossbar_cells_occupied_3d']} of "
        f"{summary['crossbar_cells']} on the 3D scan's map, "
        f"{summary['crossbar_cells_occupied_2d']} on the 2D scan's; the posts: "
        f"{summary['post_cells_occupied_2d']} cells on the 2D map"])
    return 0 if ok else 1


def _cmd_fig11(args) -> int:
    from mssr_drake.experiments.localization import run_fig11

    _prepare_out(args.out, args.overwrite)
    summary = run_fig11(args.out, scenario_file=args.scenario_file, overrides=args.overrides)
    lines = [f"fig. 11 (the EKF's sensor configurations on one run in {summary['world']}): the "
             f"robot {'reached' if summary['reached_goal'] else 'did NOT reach'} its last "
             f"waypoint; fusion improves the position RMSE "
             f"{_num(summary['fusion_improvement_factor'], '.1f', 'x')}"]
    lines += [f"  {name}: RMSE {_num(100 * c['rmse_position_m'], '.2f', ' cm')} / "
              f"{_num(c['rmse_heading_deg'], '.2f', '°')}, final error "
              f"{_num(100 * c['final_position_error_m'], '.2f', ' cm')}"
              for name, c in summary["configs"].items()]
    lines += [f"  warning: {w}" for w in summary.get("warnings", [])]
    _report(args, summary, lines)
    return 0 if summary["reached_goal"] else 1


def _cmd_fig13(args) -> int:
    from mssr_drake.experiments.navigation import run_fig13

    _prepare_out(args.out, args.overwrite)
    summary = run_fig13(args.out, scenario_file=args.scenario_file, overrides=args.overrides)
    runs = {r["name"]: r for r in summary["runs"]}
    ok = all(runs[n]["reached_goal"] and runs[n]["collisions"] == 0
             for n in ("arch", "arch+obstacle"))
    _report(args, summary, [
        "fig. 13-14 (navigation on the 3D scan's map): "
        + ("both arch runs reached the goal without a collision" if ok else
           "an arch run FAILED")] + [f"  {name}: {_navigation_line(r)}"
                                     for name, r in runs.items()])
    return 0 if ok else 1


def _cmd_navigate(args) -> int:
    from mssr_drake.experiments.map_localization import localization_line
    from mssr_drake.experiments.navigation import DEFAULT_NAVIGATION_SCENARIO, run_navigate

    _prepare_out(args.out, args.overwrite)
    summary = run_navigate(args.out, world=args.world, start=args.start, goal=args.goal,
                           map=args.map, localize=args.localize,
                           scenario_file=args.scenario_file,
                           scenario_name=args.scenario_name or DEFAULT_NAVIGATION_SCENARIO,
                           overrides=args.overrides)
    lines = [f"navigate in {summary['world']} from {_pose_text(summary['start'])} to "
             f"{_pose_text(summary['goal'])}: " + _navigation_line(summary)]
    located = localization_line(summary.get("localization", {}))
    if located:
        lines.append("  " + located)
    _report(args, summary, lines)
    if not summary["reached_goal"]:
        print(f"mssr: the goal was not reached: {summary.get('failure', '')}", file=sys.stderr)
        return 1
    if summary["collisions"]:
        print(f"mssr: the robot collided {summary['collisions']} time(s) "
              f"(min clearance {summary['min_clearance_m']:.3f} m, "
              f"{summary['min_clearance_geometry']})", file=sys.stderr)
        return 1
    return 0


def _cmd_hw_probe(args) -> int:
    from mssr_drake.hw.commands import ProbeError, probe

    _prepare_out(args.out, args.overwrite)
    try:
        summary = probe(args.device, args.port, count=args.count, out=args.out,
                        timeout=args.timeout, baud=args.baud)
    except ProbeError as e:          # the device did not answer as it should: exit 1
        print(f"mssr: {e}", file=sys.stderr)
        return 1
    _report(args, summary, [f"{args.device} on {args.port}: {summary['readings']} of "
                            f"{summary['requested']} readings"])
    return 0


def _cmd_hw_run(args) -> int:
    from mssr_drake.hw.run import run_hardware
    from mssr_drake.scenario import load_scenario

    scenario = load_scenario(filename=args.scenario_file, scenario_name=args.scenario_name,
                             scenario_text=args.overrides)
    from mssr_drake.hw.record import RecordError

    if args.map is not None or args.localize is not None:
        from mssr_drake.experiments.navigation import check_known_map, fit_map_to_known_map

        if args.map is not None:
            scenario.localization.map = str(args.map)
        if args.localize is not None:
            scenario.localization.mode = args.localize
        check_known_map(scenario)
        fit_map_to_known_map(scenario)
    _prepare_out(args.out, args.overwrite)
    try:
        summary = run_hardware(scenario, args.out, record=args.record)
    except RecordError as e:
        raise UsageError(str(e)) from None
    summary.pop("estimates")
    _report(args, summary, [_hardware_line(summary)])
    return 0 if summary["reached_goal"] else 1


def _cmd_hw_replay(args) -> int:
    from mssr_drake.hw.record import RecordError
    from mssr_drake.hw.run import replay_recording

    _prepare_out(args.out, args.overwrite)
    try:
        summary = replay_recording(args.recording, args.out)
    except (RecordError, OSError) as e:
        raise UsageError(str(e)) from None
    summary.pop("estimates")
    _report(args, summary, [_hardware_line(summary)])
    return 0


def _hardware_line(summary: dict) -> str:
    end = summary["final_estimate"]
    return (f"{summary['command']}: {'reached the goal' if summary['reached_goal'] else 'ended'}"
            f" ({summary['ended']}) after {summary['time_s']:.1f} s; last estimate "
            + (f"({end[0]:.3f} m, {end[1]:.3f} m, {end[2]:.3f} rad)" if end else "none"))


def _cmd_hw_emulate(args) -> int:
    from mssr_drake.hw.commands import make_emulator

    if args.device == "robot":       # all six, driven by a simulated robot in the world
        from mssr_drake.hw.emulators.robot import EmulatedRobot
        from mssr_drake.scenario import load_scenario

        scenario = load_scenario(filename=args.scenario_file, scenario_name=args.scenario_name,
                                 scenario_text=args.overrides)
        if scenario.world is None:
            raise UsageError("mssr hw emulate robot: the scenario needs a world")
        with EmulatedRobot(scenario) as robot:
            print("hardware: {" + ", ".join(f"{k}: '{v}'" for k, v in robot.ports().items())
                  + "}", flush=True)
            deadline = time.monotonic() + args.seconds if args.seconds else None
            while deadline is None or time.monotonic() < deadline:
                time.sleep(0.1)
        return 0
    with make_emulator(args.device) as device:
        print(device.path, flush=True)
        deadline = time.monotonic() + args.seconds if args.seconds else None
        while deadline is None or time.monotonic() < deadline:
            time.sleep(0.1)
    return 0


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


def _cmd_map(args) -> int:
    from mssr_drake.experiments.mapping import run_map

    _prepare_out(args.out, args.overwrite)
    summary = run_map(args.out, world=args.world, pose_deg=args.pose,
                      scenario_file=args.scenario_file, scenario_name=args.scenario_name,
                      overrides=args.overrides)
    _report(args, summary, [
        f"map of {Path(summary['world']).name} from {_pose_text(summary['pose'])}: "
        f"{summary['points']} points from {summary['frames']} frames, "
        f"{summary['points_in_band']} in the band {summary['height_band_m'][0]:g}-"
        f"{summary['height_band_m'][1]:g} m",
        f"  {summary['grid_shape'][0]} x {summary['grid_shape'][1]} cells of "
        f"{summary['resolution_m']:g} m: {summary['occupied_cells']} occupied, "
        f"{summary['free_cells']} free, {summary['unknown_cells']} unknown"])
    return 0


def _metres(text: str) -> float:
    """A length [m] above 0 (and at most 100)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected metres, got {text!r}") from None
    if not (0 < value <= 100 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"must be above 0 and at most 100 m, not {text}")
    return value


def _share(text: str) -> float:
    """A share within 0 … 1."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a share within 0 … 1, got {text!r}") from None
    if not (0 <= value <= 1):
        raise argparse.ArgumentTypeError(f"must be within 0 … 1, not {text}")
    return value


def _cmd_world_from_map(args) -> int:
    from mssr_drake.map_world import world_from_map

    _prepare_out(args.out, args.overwrite)
    s = world_from_map(args.map, args.out, wall_height=args.wall_height, unknown=args.unknown,
                       changes=args.changes, seed=args.seed)
    cells = s["cells"]
    lines = [
        f"world from {Path(s['map']).name}: {s['boxes']} boxes {s['wall_height_m']:g} m tall "
        f"over {cells['walls']} cells ({cells['rows']} x {cells['cols']} of "
        f"{s['resolution_m']:g} m; unknown cells {s['unknown_cells_are']})",
        f"  x {s['bounds']['x'][0]:.2f} … {s['bounds']['x'][1]:.2f} m, "
        f"y {s['bounds']['y'][0]:.2f} … {s['bounds']['y'][1]:.2f} m; "
        f"use it as --world {Path(s['world'])}"]
    if "changes" in s:
        c = s["changes"]
        lines.append(f"  the building as it is now (seed {c['seed']}): {c['removed']} pieces of "
                     f"wall gone, {c['moved']} things moved, {c['gone']} gone, {c['added']} new "
                     "— the map is stale")
    _report(args, s, lines)
    return 0


def _dask_security(address: str, *, security_file: Path | None, insecure: bool):
    """The trust policy for ``--dask``, decided before anything connects.

    A Dask scheduler is trusted code: what it sends back is unpickled, so it can run
    anything on this machine. Plain ``tcp://`` (or ``ws://``) is accepted for a loopback
    address; a remote scheduler needs ``tls://`` (or ``wss://``) with the certificates of a
    security file (YAML: ``tls_ca_file``, ``tls_client_cert``, ``tls_client_key``, paths
    relative to the file), or an explicit ``--dask-insecure``. Returns a
    ``distributed.Security`` or None."""
    import ipaddress
    from urllib.parse import urlsplit

    scheme, _, rest = address.rpartition("://") if "://" in address else ("tcp", "", address)
    try:
        host = urlsplit(f"//{rest}").hostname or ""
    except ValueError:
        raise UsageError(f"--dask {address}: not an address (e.g. tcp://127.0.0.1:8786)") from None
    if scheme not in ("tcp", "tls", "ws", "wss", "inproc"):
        raise UsageError(f"--dask {address}: unknown protocol {scheme!r} (tcp, tls, ws, wss)")
    try:
        loopback = host == "localhost" or ipaddress.ip_address(host).is_loopback
    except ValueError:
        loopback = False
    encrypted = scheme in ("tls", "wss")
    if security_file is None:
        if encrypted:
            raise UsageError(f"--dask {address}: tls needs --dask-security FILE (the CA and "
                             "this client's certificate and key)")
        if not (loopback or scheme == "inproc" or insecure):
            raise UsageError(
                f"--dask {address}: a scheduler can run any code on this machine, and plain "
                f"{scheme}:// to {host or 'it'} is neither encrypted nor authenticated; use "
                "tls:// with --dask-security FILE, or --dask-insecure if you trust the network")
        return None
    if not encrypted:
        raise UsageError(f"--dask {address}: --dask-security is for tls:// or wss:// addresses")
    return _read_security(security_file)


def _read_security(path: Path):
    import yaml

    try:
        from distributed import Security
    except ImportError:
        raise UsageError("--dask needs the distributed package: "
                         "pip install 'mssr-drake[dask]'") from None
    try:
        spec = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as e:
        raise UsageError(f"--dask-security {path}: cannot read: {e}") from None
    except yaml.YAMLError as e:
        raise UsageError(f"--dask-security {path}: not YAML: {' '.join(str(e).split())[:120]}") \
            from None
    keys = ("tls_ca_file", "tls_client_cert", "tls_client_key")
    if not isinstance(spec, dict) or set(spec) != set(keys):
        raise UsageError(f"--dask-security {path}: needs exactly the keys {', '.join(keys)}")
    files = {}
    for key in keys:
        file = (path.parent / str(spec[key])).resolve()
        if not file.is_file():
            raise UsageError(f"--dask-security {path}: {key}: no file {file}")
        files[key] = str(file)
    return Security(**files, require_encryption=True)


def _connect_dask(Client, address, seconds: float = 20.0, security=None):
    """A Dask client, or a one-line UsageError: refused, not a Dask scheduler (a peer that
    answers but never speaks Dask would hang the handshake: it runs in a daemon thread
    given ``seconds``), a bad address."""
    import threading

    result = {}

    def connect():
        try:
            result["client"] = Client(address, timeout=10, security=security)
        except Exception as e:  # refused, not Dask, a bad address, a time-out
            result["error"] = e

    thread = threading.Thread(target=connect, daemon=True)
    thread.start()
    thread.join(seconds)
    if "client" in result:
        return result["client"]
    e = result.get("error")
    if e is None:
        raise UsageError(f"--dask {address}: no Dask scheduler answered within {seconds:g} s")
    first = " ".join(str(e).split())[:200]
    raise UsageError(f"--dask {address}: cannot connect: {type(e).__name__}: {first}")


def _write_study_scenario(out, scenario) -> None:
    """scenario.yaml: the study's scenario after every override, to rerun a sample with
    ``--scenario-file DIR/scenario.yaml --scenario-name study --rerun SEED``."""
    from mssr_drake.results import write_bytes_atomic
    from mssr_drake.scenario import scenario_to_text

    body = "".join("  " + line + "\n" for line in scenario_to_text(scenario).splitlines())
    write_bytes_atomic(out / "scenario.yaml", ("study:\n" + body).encode())


def _resume_out(out: Path) -> Path:
    """The folder of an unfinished study, marked running again (its samples stay)."""
    from mssr_drake.results import ResultFolder

    summary = out / "summary.json"
    if out.is_dir() and summary.is_file() and not (out / INCOMPLETE).exists():
        import json as _json

        try:
            done = not _json.loads(summary.read_text()).get("interrupted", False)
        except ValueError:
            done = False
        if done:
            raise UsageError(f"--resume {out}: the study there is complete (nothing to resume)")
    folder = ResultFolder(out, command=" ".join(sys.argv))
    folder.resume()
    _current_out.append(folder)
    return out


def _cmd_montecarlo(args) -> int:
    from mssr_drake.analysis.montecarlo import (
        RecordLog,
        StudyInterrupted,
        local_executor,
        run_sample,
        run_study,
        write_study,
    )
    from mssr_drake.experiments.studies import STUDIES
    from mssr_drake.scenario import load_scenario, scenario_to_text

    study = STUDIES[args.study]
    done = []
    if args.resume is not None:
        if args.overrides or args.scenario_file or args.scenario_name or args.rerun is not None \
                or args.world is not None or args.map is not None or args.global_localization \
                or args.kidnap:
            raise UsageError("--resume runs the study's own scenario (DIR/scenario.yaml) and "
                             "samples: no --set, --scenario-file, --scenario-name, --rerun, "
                             "--world, --map, --global or --kidnap")
        header, done = RecordLog.read(args.resume)
        if header["study"] != study.name:
            raise UsageError(f"--resume {args.resume}: holds a {header['study']} study, "
                             f"not {study.name}")
        scenario = load_scenario(filename=args.resume / "scenario.yaml", scenario_name="study")
        runs, seed = header["runs"], header["seed"]
        args.out = _resume_out(args.resume)
    else:
        scenario = load_scenario(filename=args.scenario_file,
                                 scenario_name=args.scenario_name or f"montecarlo_{args.study}",
                                 scenario_text=args.overrides)
        if study.name == "localization":
            _localization_study_scenario(scenario, args)
        elif args.map is not None or args.global_localization or args.kidnap:
            raise UsageError(f"mssr montecarlo {study.name}: --map, --global and --kidnap are "
                             "for the localization study")
        elif args.world is not None:
            if study.name != "navigation":
                raise UsageError(f"mssr montecarlo {study.name}: --world is for the "
                                 "navigation and localization studies")
            from mssr_drake.experiments.navigation import fit_map_to_world
            from mssr_drake.world import resolve_world_path

            resolve_world_path(str(args.world))       # (a missing world: one line, now)
            scenario.world = str(args.world)
            scenario.navigation.study_pairs = True
            fit_map_to_world(scenario)
        runs, seed = args.runs, args.seed
        _prepare_out(args.out, args.overwrite)
    start = time.perf_counter()
    if args.rerun is not None:
        records = [run_sample(study.sample, scenario_to_text(scenario), 0, args.rerun)]
        _write_study_scenario(args.out, scenario)
        summary = write_study(args.out, study.name, records, runs=1, seed=seed,
                              backend=f"this process, sample seed {args.rerun}", workers=1,
                              wall_s=time.perf_counter() - start, report=study.report,
                              settings=study.settings)
        _report(args, summary, _study_lines(summary))
        return 0 if summary["succeeded"] == 1 else 1
    client = (_dask_client(args.dask, security_file=args.dask_security,
                           insecure=args.dask_insecure)
              if args.dask else None)                           # (a bad address: no files)
    _write_study_scenario(args.out, scenario)        # first: what a resume needs
    log = RecordLog(args.out, study=study.name, runs=runs, seed=seed)
    stopped = None
    try:
        if client is not None:
            backend, workers = f"dask {args.dask}", None
            with client:
                records = run_study(study.sample, scenario, runs=runs, seed=seed,
                                    executor=client.get_executor(pure=False),
                                    progress=not args.quiet,
                                    label=study.name, done=done, on_record=log.append)
        else:
            backend, workers = "local processes", args.workers
            with local_executor(args.workers) as executor:
                records = run_study(study.sample, scenario, runs=runs, seed=seed,
                                    executor=executor, progress=not args.quiet,
                                    label=study.name, done=done, on_record=log.append)
    except StudyInterrupted as e:       # Ctrl-C, SIGTERM: keep what is done
        records, stopped = e.records, e.cause
    finally:
        log.close()
    summary = write_study(args.out, study.name, records, runs=runs, seed=seed,
                          backend=backend, workers=workers, wall_s=time.perf_counter() - start,
                          report=study.report, settings=study.settings,
                          interrupted=stopped is not None)
    if stopped is not None:
        print(f"mssr: {len(records)} of {runs} samples done; resume with "
              f"mssr montecarlo {study.name} --resume {args.out}", file=sys.stderr)
        raise stopped                   # exit 130 or 143; the folder stays marked unfinished
    _report(args, summary, _study_lines(summary))
    return 0 if summary["succeeded"] == runs else 1


def _localization_study_scenario(scenario, args) -> None:
    """The localization study's scenario: its world and the building's map (both needed), how
    the robot localizes, and whether it is kidnapped on its way."""
    from mssr_drake.experiments.navigation import check_known_map, fit_map_to_known_map
    from mssr_drake.world import resolve_world_path

    if args.world is None or args.map is None:
        raise UsageError("mssr montecarlo localization needs --world W (the building to "
                         "simulate) and --map MAP.yaml (its map, which the robot localizes on)")
    resolve_world_path(str(args.world))              # (a missing world: one line, now)
    scenario.world = str(args.world)
    scenario.localization.map = str(args.map)
    scenario.localization.mode = "global" if args.global_localization else "tracking"
    scenario.localization.study_kidnap = bool(args.kidnap)
    scenario.navigation.study_pairs = True
    check_known_map(scenario)
    fit_map_to_known_map(scenario)


def _dask_client(address: str, *, security_file=None, insecure=False):
    """A Dask client of ``address`` with a worker, or a one-line UsageError; the address is
    held to the trust policy (:func:`_dask_security`) before anything connects."""
    security = _dask_security(address, security_file=security_file, insecure=insecure)
    try:
        from distributed import Client
    except ImportError:
        raise UsageError("--dask needs the distributed package: "
                         "pip install 'mssr-drake[dask]'") from None
    client = _connect_dask(Client, address, security=security)
    try:
        client.wait_for_workers(1, timeout=30)
    except Exception:
        client.close()
        raise UsageError(f"--dask {address}: the scheduler has no workers (waited 30 s)") from None
    return client


def _study_lines(summary: dict, metrics_per_config: int = 4) -> list[str]:
    """A study for a person: how many samples ran, the first few metrics of each
    configuration as mean [95% interval], and the study's own verdicts (true/false)."""
    lines = [f"montecarlo {summary['study']}: {summary['succeeded']} of {summary['runs']} "
             f"samples ran ({len(summary['failures'])} failed) in "
             f"{summary['wall_time_s']:.1f} s on {summary['backend']}"]
    if summary["failures"]:
        first = summary["failures"][0]
        lines.append(f"  the first failure: sample {first['index']} (seed {first['seed']}): "
                     f"{' '.join(str(first['error']).split())[:160]} (rerun it alone with "
                     f"--rerun {first['seed']})")
    for config, metrics in summary["configs"].items():
        shown = [f"{name} {_num(m['mean'], '.4g')} [{_num(m['ci95'][0], '.3g')}, "
                 f"{_num(m['ci95'][1], '.3g')}]"
                 for name, m in list(metrics.items())[:metrics_per_config]]
        lines.append(f"  {config}: " + ", ".join(shown))
    for key, value in summary.items():
        if isinstance(value, dict) and key != "configs":
            flags = [f"{k} {v}" for k, v in value.items() if isinstance(v, bool)]
            if flags:
                lines.append(f"  {key}: " + ", ".join(flags))
    return lines


def _cmd_simulate(args) -> int:
    from mssr_drake.experiments.pose_control import plot_pose_runs, run_pose_control
    from mssr_drake.results import write_json
    from mssr_drake.scenario import load_scenario

    scenario = load_scenario(filename=args.scenario_file, scenario_name=args.scenario_name,
                             scenario_text=args.overrides)
    _prepare_out(args.out, args.overwrite)
    name = args.scenario_name or DEFAULT_SCENARIO_NAME
    summary, log = run_pose_control(scenario, args.out, name=name)
    figures = plot_pose_runs([(summary, log)], args.out, title=f"Pose control: {name}",
                             combined="pose_control.png")
    summary["figures"] = [p.name for p in figures]
    write_json(args.out / "summary.json", summary)
    _report(args, summary, [f"pose control ({name}) from {_pose_text(summary['start'])} to "
                            f"{_pose_text(summary['goal'])}: {_pose_control_line(summary)}"])
    return 0 if summary["reached_goal"] else 1


def _cmd_stability(args) -> int:
    from mssr_drake.analysis.stability import run_stability_analysis
    from mssr_drake.scenario import load_scenario

    scenario = load_scenario(filename=args.scenario_file, scenario_name=args.scenario_name,
                             scenario_text=args.overrides)
    _prepare_out(args.out, args.overwrite)
    summary = run_stability_analysis(scenario, args.out, initial_conditions=args.initial_conditions,
                                     seed=args.seed)
    _report(args, summary, _stability_lines(summary))
    return 0 if summary["verdict"]["stable"] else 1


def _stability_lines(s: dict) -> list[str]:
    d, lin, sd = s["d_convergence"], s["e_linearization"], s["e_sampled_data_linearization"]
    yes = {True: "yes", False: "NO"}
    return [
        f"stability of the pose controller (k_v {s['gains']['k_v']:g}, k_alpha "
        f"{s['gains']['k_alpha']:g}, h {s['gains']['h']:g}): "
        + ("STABLE" if s["verdict"]["stable"] else "NOT shown stable"),
        f"  a  Vdot = -k_v rho^2 cos^2(alpha) - k_alpha alpha^2 (symbolic): "
        f"{yes[s['a_symbolic_proof']['holds']]}",
        f"  b  the law as printed (eq. 20 with its /rho): Vdot > 0 on "
        f"{100 * s['b_printed_law']['fraction_of_grid_with_vdot_positive']:.1f}% of the grid",
        f"  c  Vdot <= 0 under the speed limits' saturation: "
        f"{yes[s['c_saturation']['vdot_nonpositive']]}",
        f"  d  {100 * d['fraction_converged']:.1f}% of {d['initial_conditions']} initial "
        f"conditions converge, V non-increasing: {yes[d['lyapunov_nonincreasing']]}",
        f"  e  locally exponentially stable: {yes[lin['locally_exponentially_stable']]}; "
        f"sampled-data Schur stable: {yes[sd['schur_stable']]}"]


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

    experiment = commands.add_parser("experiment", help="reproduce one of the paper's experiments")
    experiments = experiment.add_subparsers(dest="experiment", required=True, metavar="NAME")
    fig12 = experiments.add_parser(
        "fig12", help="fig. 12: Lyapunov control from (0,0,0) to (2,2,30/60/90°)")
    _add_out(fig12)
    _add_scenario_options(fig12, with_name=False)
    fig12.set_defaults(run=_cmd_fig12)

    fig11 = experiments.add_parser(
        "fig11", help="fig. 11: the trajectory each EKF configuration estimates on one run")
    _add_out(fig11)
    _add_scenario_options(fig11, with_name=False)
    fig11.set_defaults(run=_cmd_fig11)

    fig13 = experiments.add_parser(
        "fig13", help="fig. 13-14: navigation through the arch corridor on the 3D scan's map "
                      "(arch, arch+obstacle, arch_2d_only)")
    _add_out(fig13)
    _add_meshcat(fig13)
    _add_scenario_options(fig13, with_name=False)
    fig13.set_defaults(run=_cmd_fig13)

    fig5 = experiments.add_parser(
        "fig5", help="fig. 4-5: the 3D sweep in the arch corridor, its band, the 3D vs 2D map")
    _add_out(fig5)
    _add_scenario_options(fig5, with_name=False)
    fig5.set_defaults(run=_cmd_fig5)

    mapping = commands.add_parser("map", help="one stationary 3D sweep into a navigation map")
    mapping.add_argument("--world", required=True,
                         help="an SDF world (a path, or a name in models/worlds/)")
    mapping.add_argument("--pose", type=_pose, required=True, metavar="x,y,theta_deg",
                         help="where the robot stands: x [m], y [m], heading [deg]")
    _add_out(mapping)
    _add_meshcat(mapping)
    _add_scenario_options(mapping)
    mapping.set_defaults(run=_cmd_map)

    world = commands.add_parser("world", help="worlds to simulate in")
    world_commands = world.add_subparsers(dest="world_command", required=True,
                                          metavar="COMMAND")
    from_map = world_commands.add_parser(
        "from-map", help="a ROS map_server map (its YAML and image) made into an SDF world: "
                         "its occupied cells as boxes on a floor")
    from_map.add_argument("map", type=Path, metavar="MAP.yaml",
                          help="the map's YAML (trinary, scale or raw; its image beside it "
                               "or where it says)")
    from_map.add_argument("--wall-height", type=_metres, default=2.0, metavar="H",
                          help="the boxes' height [m] (default: 2.0)")
    from_map.add_argument("--unknown", choices=("free", "occupied"), default="free",
                          help="what unknown cells are (default: free)")
    from_map.add_argument("--changes", type=_share, default=0.0, metavar="SHARE",
                          help="the building as it is now, not as the map was drawn: this "
                               "share of the map's walls and furniture changed (pieces of walls "
                               "gone, furniture moved, new things), e.g. 0.2 (default: 0)")
    from_map.add_argument("--seed", type=_nonnegative_int, default=0,
                          help="the seed of --changes (default: 0)")
    _add_out(from_map)
    from_map.set_defaults(run=_cmd_world_from_map)

    navigate = commands.add_parser(
        "navigate", help="scan, map, plan and drive to a goal with the EKF in the loop")
    navigate.add_argument("--world", default=None,
                          help="an SDF world (a path, or a name in models/worlds/); default: "
                               "the scenario's")
    navigate.add_argument("--start", type=_pose, default=None, metavar="x,y,theta_deg",
                          help="the start pose (default: the scenario's)")
    navigate.add_argument("--goal", type=_pose, default=None, metavar="x,y,theta_deg",
                          help="the goal pose (default: the scenario's)")
    _add_map_options(navigate)
    _add_out(navigate)
    _add_meshcat(navigate)
    from mssr_drake.experiments.navigation import DEFAULT_NAVIGATION_SCENARIO

    _add_scenario_options(navigate, default_name=DEFAULT_NAVIGATION_SCENARIO)
    navigate.set_defaults(run=_cmd_navigate)

    hw = commands.add_parser("hw", help="the real robot's serial devices")
    hw_commands = hw.add_subparsers(dest="hw_command", required=True, metavar="COMMAND")
    devices = ["lms", "tilt", "base", "compass", "sonar", "camera"]
    probe = hw_commands.add_parser("probe", help="read a few readings from one device")
    probe.add_argument("device", choices=devices)
    probe.add_argument("--port", required=True,
                       help="a pyserial URL: /dev/ttyUSB0, socket://host:port, rfc2217://...")
    probe.add_argument("--count", type=_positive_int, default=10,
                       help="how many readings (default: 10)")
    probe.add_argument("--timeout", type=_seconds, default=10.0,
                       help="at most this long [s] (default: 10)")
    probe.add_argument("--baud", type=_baud, default=None,
                       help="the port's rate (default: the device's usual one)")
    _add_out(probe)
    probe.set_defaults(run=_cmd_hw_probe)
    run = hw_commands.add_parser(
        "run", help="the navigation diagram on the robot's serial devices, in real time")
    run.add_argument("--record", default=None, metavar="FILE",
                     help="keep every port's bytes in FILE (append-only; mssr hw replay)")
    _add_map_options(run)
    _add_out(run)
    _add_meshcat(run)
    _add_scenario_options(run)
    run.set_defaults(run=_cmd_hw_run)
    replay = hw_commands.add_parser("replay", help="a recorded run through the same diagram")
    replay.add_argument("recording", help="the FILE of mssr hw run --record")
    _add_out(replay)
    replay.set_defaults(run=_cmd_hw_replay)
    emulate = hw_commands.add_parser(
        "emulate", help="stand in for one device on a pseudo-terminal (prints its path)")
    emulate.add_argument("device", choices=devices + ["robot"],
                         help="one device (fixed readings), or robot: all six driven by a "
                              "simulated robot in the scenario's world (prints the hardware "
                              "keys for --set)")
    emulate.add_argument("--seconds", type=_seconds, default=0.0,
                         help="stop after this long (default: until Ctrl-C)")
    _add_scenario_options(emulate)
    emulate.set_defaults(run=_cmd_hw_emulate)

    montecarlo = commands.add_parser("montecarlo", help="a Monte Carlo study over many samples")
    from mssr_drake.experiments.studies import STUDIES

    montecarlo.add_argument("study", choices=list(STUDIES),
                            help="; ".join(f"{s.name}: {s.description}" for s in STUDIES.values())
                            .replace("%", "%%"))
    montecarlo.add_argument("--runs", type=_positive_int, default=20,
                            help="how many samples (default: 20)")
    montecarlo.add_argument("--world", default=None,
                            help="navigation: random start/goal pairs in this SDF world's free "
                                 "space (a path existing on its true geometry) instead of "
                                 "random corridors")
    montecarlo.add_argument("--map", type=Path, default=None, metavar="MAP.yaml",
                            help="localization: the building's map (map_server YAML) the robot "
                                 "localizes on, the world (--world) being the building itself")
    montecarlo.add_argument("--global", dest="global_localization", action="store_true",
                            help="localization: the robot is not told where it starts")
    montecarlo.add_argument("--kidnap", action="store_true",
                            help="localization: each robot is carried 5-20 m on its way, "
                                 "without being told")
    montecarlo.add_argument("--seed", type=_nonnegative_int, default=0,
                            help="the study's seed (default: 0)")
    montecarlo.add_argument("--workers", type=_positive_int, default=os.cpu_count() or 1,
                            help="local worker processes (default: every core)")
    montecarlo.add_argument("--dask", metavar="ADDRESS", default=None,
                            help="run on a Dask cluster instead, e.g. tcp://127.0.0.1:8786. The "
                                 "scheduler is trusted code: it can run anything on this machine"
                                 ". tcp:// only to this machine (loopback); a remote one needs "
                                 "tls:// and --dask-security, or --dask-insecure")
    montecarlo.add_argument("--dask-security", type=Path, metavar="FILE", default=None,
                            help="YAML with tls_ca_file, tls_client_cert, tls_client_key (paths "
                                 "relative to FILE) for a tls:// scheduler")
    montecarlo.add_argument("--dask-insecure", action="store_true",
                            help="accept a plain tcp:// scheduler that is not on this machine "
                                 "(anyone on the network path could run code here)")
    montecarlo.add_argument("--rerun", type=_nonnegative_int, metavar="SAMPLE_SEED", default=None,
                            help="rerun the one sample whose seed samples.csv gives")
    # the folder: a new study's --out, or the interrupted study's folder to resume (one)
    folder = montecarlo.add_mutually_exclusive_group(required=True)
    folder.add_argument("--out", type=Path, default=None, help="the result folder")
    folder.add_argument("--resume", type=Path, metavar="DIR", default=None,
                        help="run only the samples missing from an interrupted study's "
                             "folder DIR (with its own scenario, runs and seed); the files "
                             "are then those of an uninterrupted run")
    montecarlo.add_argument("--overwrite", action="store_true",
                            help="replace the results of an earlier run in --out")
    _add_output_options(montecarlo)
    _add_scenario_options(montecarlo, default_name="montecarlo_STUDY (e.g. montecarlo_ekf)")
    montecarlo.set_defaults(run=_cmd_montecarlo)

    simulate = commands.add_parser("simulate", help="one pose-control run of a scenario")
    _add_out(simulate)
    _add_scenario_options(simulate)
    simulate.set_defaults(run=_cmd_simulate)

    stability = commands.add_parser("stability", help="the pose controller's stability analysis")
    _add_out(stability)
    _add_scenario_options(stability)
    stability.add_argument("--initial-conditions", type=_bounded_int(100_000), default=1200,
                           help="how many initial conditions the convergence study covers "
                                "(default: 1200, at most 100000)")
    stability.add_argument("--seed", type=_nonnegative_int, default=0,
                           help="the seed of the sampled studies (default: 0)")
    stability.set_defaults(run=_cmd_stability)
    return parser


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


@contextlib.contextmanager
def _live_view(args):
    """With ``--meshcat`` (or ``--meshcat-port``), a Meshcat on 127.0.0.1 for the run, its
    URL on stderr."""
    port = getattr(args, "meshcat_port", None)
    if not (getattr(args, "meshcat", False) or port is not None):
        yield None
        return
    from mssr_drake.live_view import live_meshcat

    with contextlib.ExitStack() as stack:
        try:
            meshcat = stack.enter_context(live_meshcat(port))
        except RuntimeError as e:    # the port is taken, or no socket can be had
            where = f"port {port}" if port is not None else "ports 7000-7099"
            raise UsageError(f"--meshcat: cannot start Meshcat on 127.0.0.1 {where}: "
                             f"{' '.join(str(e).split())[:160]}") from None
        print(f"mssr: watch the run live at {meshcat.web_url()}", file=sys.stderr, flush=True)
        yield meshcat


class Terminated(KeyboardInterrupt):
    """SIGTERM, which ends a command as Ctrl-C does (cleanly), with exit status 143."""


def _on_signal(signum, frame):
    """Ctrl-C and SIGTERM: recorded (so that a raise a callback swallows is raised again at
    the run's next step) and raised."""
    from mssr_drake.progress import request_stop

    stop = Terminated if signum == signal.SIGTERM else KeyboardInterrupt
    request_stop(stop)
    raise stop()


def main(argv=None) -> int:
    import threading

    parser = make_parser()
    args = parser.parse_args(_join_negative_poses(list(sys.argv[1:] if argv is None else argv)))
    _current_out.clear()
    from mssr_drake.progress import show_progress, watch_stops

    previous = {}
    if threading.current_thread() is threading.main_thread():
        for signum in (signal.SIGINT, signal.SIGTERM):
            if signal.getsignal(signum) is not signal.SIG_IGN:   # (a background job's SIGINT)
                previous[signum] = signal.signal(signum, _on_signal)
        watch_stops(True)
    unraisable = sys.unraisablehook

    def quiet_interrupts(hook):            # a swallowed Ctrl-C: recorded, raised again soon
        if not isinstance(hook.exc_value, KeyboardInterrupt):
            unraisable(hook)

    sys.unraisablehook = quiet_interrupts
    completed = False
    try:

        with show_progress(not getattr(args, "quiet", False)), _live_view(args):
            code = args.run(args)
        completed = True
        return code
    except MssrError as e:           # every typed error of the package: one line
        print(f"mssr: error: {e}", file=sys.stderr)
        return 2
    except OSError as e:  # a result file that cannot be written, a disk that is full
        print(f"mssr: error: {e.filename or ''}: {e.strerror or e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as e:
        terminated = isinstance(e, Terminated)
        kept = _end_out(completed=False)
        print(f"mssr: {'terminated' if terminated else 'interrupted'}"
              + (f"; what was written is in {kept[0]}, marked unfinished ({INCOMPLETE})"
                 if kept else ""), file=sys.stderr)
        return 143 if terminated else 130
    finally:
        _end_out(completed=completed)
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        watch_stops(False)
        sys.unraisablehook = unraisable


if __name__ == "__main__":
    sys.exit(main())
