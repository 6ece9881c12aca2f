"""The ``mssr`` command.

    mssr experiment fig12 --out DIR      the paper's fig. 12 (Lyapunov pose control)
    mssr experiment fig5 --out DIR       fig. 4-5: the 3D sweep, the height band, the 2D map
    mssr experiment fig11 --out DIR      fig. 11: the EKF configurations on one run
    mssr map --world W --pose x,y,θ --out DIR   one stationary 3D sweep into a navigation map
    mssr montecarlo ekf|noise --runs N --seed S --workers K [--dask ADDR] --out DIR
    mssr simulate --out DIR              one pose-control run of a scenario
    mssr stability --out DIR             the controller's stability analysis

Scenario options, as Drake's hardware_sim takes them: ``--scenario-file F``
(default models/mssr.scenarios.yaml), ``--scenario-name NAME`` (default
``default``) and ``--set 'YAML'`` (repeatable, applied in order). A user
mistake ends with a one-line message and exit status 2, never a traceback.
"""

import argparse
import json
import os
import sys
from pathlib import Path

from mssr_drake.errors import MssrError
from mssr_drake.scenario import DEFAULT_SCENARIO_FILE, DEFAULT_SCENARIO_NAME


def _add_scenario_options(parser, *, with_name=True):
    parser.add_argument("--scenario-file", type=Path, default=None,
                        help=f"YAML file of named scenarios (default: {DEFAULT_SCENARIO_FILE})")
    if with_name:
        parser.add_argument("--scenario-name", default=None,
                            help=f"the scenario to run (default: {DEFAULT_SCENARIO_NAME})")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="YAML",
                        help="YAML that overrides scenario keys, e.g. --set 'controller: {k_v: 0.4}'")


def _add_out(parser):
    parser.add_argument("--out", type=Path, required=True, help="the result folder")


class UsageError(MssrError, ValueError):
    """A command-line mistake that is not a scenario's."""


def _prepare_out(out: Path) -> Path:
    """Creates the result folder up front, so a bad --out fails before the run, not after."""
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise UsageError(f"--out {out}: cannot create the folder: {e.strerror}") from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise UsageError(f"--out {out}: the folder is not writable")
    return out


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, not {value}")
    return value


def _print_summary(summary: dict, out: Path) -> None:
    print(json.dumps(summary, indent=2))
    print(f"results in {out}", file=sys.stderr)


def _cmd_fig12(args) -> int:
    from mssr_drake.experiments.pose_control import run_fig12

    _prepare_out(args.out)
    summary = run_fig12(args.out, scenario_file=args.scenario_file, overrides=args.overrides)
    _print_summary(summary, args.out)
    return 0 if summary["all_reached_goal"] else 1


def _cmd_fig5(args) -> int:
    from mssr_drake.experiments.mapping import run_fig5

    _prepare_out(args.out)
    summary = run_fig5(args.out, scenario_file=args.scenario_file, overrides=args.overrides)
    _print_summary({k: v for k, v in summary.items() if not k.startswith("map_")}, args.out)
    ok = summary["crossbar_cells_occupied_3d"] > 0 and summary["crossbar_cells_occupied_2d"] == 0
    return 0 if ok else 1


def _cmd_fig11(args) -> int:
    from mssr_drake.experiments.localization import run_fig11

    _prepare_out(args.out)
    summary = run_fig11(args.out, scenario_file=args.scenario_file, overrides=args.overrides)
    _print_summary(summary, args.out)
    return 0 if summary["reached_goal"] else 1


def _cmd_fig13(args) -> int:
    from mssr_drake.experiments.navigation import run_fig13

    _prepare_out(args.out)
    summary = run_fig13(args.out, scenario_file=args.scenario_file, overrides=args.overrides)
    _print_summary(summary, args.out)
    runs = {r["name"]: r for r in summary["runs"]}
    ok = all(runs[n]["reached_goal"] and runs[n]["collisions"] == 0
             for n in ("arch", "arch+obstacle"))
    return 0 if ok else 1


def _cmd_navigate(args) -> int:
    from mssr_drake.experiments.navigation import DEFAULT_NAVIGATION_SCENARIO, run_navigate

    _prepare_out(args.out)
    summary = run_navigate(args.out, world=args.world, start=args.start, goal=args.goal,
                           scenario_file=args.scenario_file,
                           scenario_name=args.scenario_name or DEFAULT_NAVIGATION_SCENARIO,
                           overrides=args.overrides)
    _print_summary(summary, args.out)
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

    _prepare_out(args.out)
    try:
        summary = probe(args.device, args.port, count=args.count, out=args.out,
                        timeout=args.timeout, baud=args.baud)
    except ProbeError as e:
        print(f"mssr: {e}", file=sys.stderr)
        return 1
    _print_summary(summary, args.out)
    return 0


def _cmd_hw_run(args) -> int:
    from mssr_drake.hw.run import run_hardware
    from mssr_drake.scenario import load_scenario

    scenario = load_scenario(filename=args.scenario_file, scenario_name=args.scenario_name,
                             scenario_text=args.overrides)
    from mssr_drake.hw.record import RecordError

    _prepare_out(args.out)
    try:
        summary = run_hardware(scenario, args.out, record=args.record)
    except RecordError as e:
        raise UsageError(str(e)) from None
    summary.pop("estimates")
    _print_summary(summary, args.out)
    return 0 if summary["reached_goal"] else 1


def _cmd_hw_replay(args) -> int:
    from mssr_drake.hw.record import RecordError
    from mssr_drake.hw.run import replay_recording

    _prepare_out(args.out)
    try:
        summary = replay_recording(args.recording, args.out)
    except (RecordError, OSError) as e:
        raise UsageError(str(e)) from None
    summary.pop("estimates")
    _print_summary(summary, args.out)
    return 0


def _cmd_hw_emulate(args) -> int:
    import time as _time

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
            deadline = _time.monotonic() + args.seconds if args.seconds else None
            while deadline is None or _time.monotonic() < deadline:
                _time.sleep(0.1)
        return 0
    with make_emulator(args.device) as device:
        print(device.path, flush=True)
        deadline = _time.monotonic() + args.seconds if args.seconds else None
        while deadline is None or _time.monotonic() < deadline:
            _time.sleep(0.1)
    return 0


def _pose(text: str):
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected x,y,theta_deg, got {text!r}") from None
    if len(values) != 3:
        raise argparse.ArgumentTypeError(f"expected three numbers x,y,theta_deg, got {text!r}")
    return values


def _cmd_map(args) -> int:
    from mssr_drake.experiments.mapping import run_map

    _prepare_out(args.out)
    summary = run_map(args.out, world=args.world, pose_deg=args.pose,
                      scenario_file=args.scenario_file, scenario_name=args.scenario_name,
                      overrides=args.overrides)
    _print_summary(summary, args.out)
    return 0


def _connect_dask(Client, address, seconds: float = 20.0):
    """A Dask client, or a one-line UsageError: refused, not a Dask scheduler (a peer that
    answers but never speaks Dask would hang the handshake: it runs in a daemon thread
    given ``seconds``), a bad address."""
    import threading

    result = {}

    def connect():
        try:
            result["client"] = Client(address, timeout=10)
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


def _cmd_montecarlo(args) -> int:
    import time as _time

    from mssr_drake.analysis.montecarlo import local_executor, run_sample, run_study, write_study
    from mssr_drake.experiments.studies import STUDIES
    from mssr_drake.scenario import load_scenario, scenario_to_text

    study = STUDIES[args.study]
    scenario = load_scenario(filename=args.scenario_file,
                             scenario_name=args.scenario_name or f"montecarlo_{args.study}",
                             scenario_text=args.overrides)
    _prepare_out(args.out)
    start = _time.perf_counter()
    if args.rerun is not None:
        records = [run_sample(study.sample, scenario_to_text(scenario), 0, args.rerun)]
        _write_study_scenario(args.out, scenario)
        summary = write_study(args.out, study.name, records, runs=1, seed=args.seed,
                              backend=f"this process, sample seed {args.rerun}", workers=1,
                              wall_s=_time.perf_counter() - start, report=study.report)
        _print_summary({k: v for k, v in summary.items() if k != "configs"}, args.out)
        return 0 if summary["succeeded"] == 1 else 1
    if args.dask:
        try:
            from distributed import Client
        except ImportError:
            raise UsageError("--dask needs the distributed package: "
                             "pip install 'mssr-drake[dask]'") from None
        client = _connect_dask(Client, args.dask)
        try:
            client.wait_for_workers(1, timeout=30)
        except Exception:
            client.close()
            raise UsageError(f"--dask {args.dask}: the scheduler has no workers (waited 30 s)") from None
        with client:
            records = run_study(study.sample, scenario, runs=args.runs, seed=args.seed,
                                executor=client.get_executor(), progress=not args.quiet,
                                label=study.name)
        backend, workers = f"dask {args.dask}", None
    else:
        with local_executor(args.workers) as executor:
            records = run_study(study.sample, scenario, runs=args.runs, seed=args.seed,
                                executor=executor, progress=not args.quiet, label=study.name)
        backend, workers = "local processes", args.workers
    summary = write_study(args.out, study.name, records, runs=args.runs, seed=args.seed,
                          backend=backend, workers=workers, wall_s=_time.perf_counter() - start,
                          report=study.report)
    _write_study_scenario(args.out, scenario)
    _print_summary({k: v for k, v in summary.items() if k != "configs"}, args.out)
    return 0 if summary["succeeded"] == args.runs else 1


def _cmd_simulate(args) -> int:
    from mssr_drake.experiments.pose_control import plot_pose_runs, run_pose_control
    from mssr_drake.results import write_json
    from mssr_drake.scenario import load_scenario

    scenario = load_scenario(filename=args.scenario_file, scenario_name=args.scenario_name,
                             scenario_text=args.overrides)
    _prepare_out(args.out)
    name = args.scenario_name or DEFAULT_SCENARIO_NAME
    summary, log = run_pose_control(scenario, args.out, name=name)
    figures = plot_pose_runs([(summary, log)], args.out, title=f"Pose control: {name}",
                             combined="pose_control.png")
    summary["figures"] = [p.name for p in figures]
    write_json(args.out / "summary.json", summary)
    _print_summary(summary, args.out)
    return 0 if summary["reached_goal"] else 1


def _cmd_stability(args) -> int:
    from mssr_drake.analysis.stability import run_stability_analysis
    from mssr_drake.scenario import load_scenario

    scenario = load_scenario(filename=args.scenario_file, scenario_name=args.scenario_name,
                             scenario_text=args.overrides)
    _prepare_out(args.out)
    summary = run_stability_analysis(scenario, args.out, initial_conditions=args.initial_conditions,
                                     seed=args.seed)
    _print_summary(summary, args.out)
    return 0 if summary["verdict"]["stable"] else 1


def make_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mssr", description=__doc__.splitlines()[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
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
    _add_scenario_options(mapping)
    mapping.set_defaults(run=_cmd_map)

    navigate = commands.add_parser(
        "navigate", help="scan, map, plan and drive to a goal with the EKF in the loop")
    navigate.add_argument("--world", default=None,
                          help="an SDF world (a path, or a name in models/worlds/); default: "
                               "the scenario's")
    navigate.add_argument("--start", type=_pose, default=None, metavar="x,y,theta_deg",
                          help="the start pose (default: the scenario's)")
    navigate.add_argument("--goal", type=_pose, default=None, metavar="x,y,theta_deg",
                          help="the goal pose (default: the scenario's)")
    _add_out(navigate)
    _add_scenario_options(navigate)
    navigate.set_defaults(run=_cmd_navigate)

    hw = commands.add_parser("hw", help="the real robot's serial devices")
    hw_commands = hw.add_subparsers(dest="hw_command", required=True, metavar="COMMAND")
    devices = ["lms", "tilt", "base", "compass", "sonar", "camera"]
    probe = hw_commands.add_parser("probe", help="read a few readings from one device")
    probe.add_argument("device", choices=devices)
    probe.add_argument("--port", required=True,
                       help="a pyserial URL: /dev/ttyUSB0, socket://host:port, rfc2217://...")
    probe.add_argument("--count", type=_positive_int, default=10, help="how many readings")
    probe.add_argument("--timeout", type=float, default=10.0, help="at most this long [s]")
    probe.add_argument("--baud", type=_positive_int, default=None,
                       help="the port's rate (default: the device's usual one)")
    _add_out(probe)
    probe.set_defaults(run=_cmd_hw_probe)
    run = hw_commands.add_parser(
        "run", help="the navigation diagram on the robot's serial devices, in real time")
    run.add_argument("--record", default=None, metavar="FILE",
                     help="keep every port's bytes in FILE (append-only; mssr hw replay)")
    _add_out(run)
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
    emulate.add_argument("--seconds", type=float, default=0.0,
                         help="stop after this long (default: until Ctrl-C)")
    _add_scenario_options(emulate)
    emulate.set_defaults(run=_cmd_hw_emulate)

    montecarlo = commands.add_parser("montecarlo", help="a Monte Carlo study over many samples")
    from mssr_drake.experiments.studies import STUDIES

    montecarlo.add_argument("study", choices=list(STUDIES),
                            help="; ".join(f"{s.name}: {s.description}" for s in STUDIES.values()))
    montecarlo.add_argument("--runs", type=_positive_int, default=20, help="how many samples")
    montecarlo.add_argument("--seed", type=int, default=0, help="the study's seed")
    montecarlo.add_argument("--workers", type=_positive_int, default=os.cpu_count() or 1,
                            help="local worker processes (default: every core)")
    montecarlo.add_argument("--dask", metavar="ADDRESS", default=None,
                            help="run on a Dask cluster instead, e.g. tcp://127.0.0.1:8786")
    montecarlo.add_argument("--quiet", action="store_true", help="no progress bar")
    montecarlo.add_argument("--rerun", type=int, metavar="SAMPLE_SEED", default=None,
                            help="rerun the one sample whose seed samples.csv gives")
    _add_out(montecarlo)
    _add_scenario_options(montecarlo)
    montecarlo.set_defaults(run=_cmd_montecarlo)

    simulate = commands.add_parser("simulate", help="one pose-control run of a scenario")
    _add_out(simulate)
    _add_scenario_options(simulate)
    simulate.set_defaults(run=_cmd_simulate)

    stability = commands.add_parser("stability", help="the pose controller's stability analysis")
    _add_out(stability)
    _add_scenario_options(stability)
    stability.add_argument("--initial-conditions", type=_positive_int, default=1200,
                           help="how many initial conditions the convergence study covers")
    stability.add_argument("--seed", type=int, default=0, help="the seed of the sampled studies")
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


def main(argv=None) -> int:
    parser = make_parser()
    args = parser.parse_args(_join_negative_poses(list(sys.argv[1:] if argv is None else argv)))
    try:
        return args.run(args)
    except MssrError as e:           # every typed error of the package: one line
        print(f"mssr: error: {e}", file=sys.stderr)
        return 2
    except OSError as e:  # a result file that cannot be written, a disk that is full
        print(f"mssr: error: {e.filename or ''}: {e.strerror or e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("mssr: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
