"""``mssr montecarlo STUDY``: a Monte Carlo study over many samples, on local processes or
a Dask cluster (its trust policy: :mod:`mssr_drake.analysis.dask_policy`), resumable, each
sample rerunnable alone from its seed."""

import os
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from mssr_drake.cli.common import (
    UsageError,
    _add_output_options,
    _add_people,
    _add_scenario_options,
    _int_at_least,
    _num,
    _positive_int,
    _prepare_out,
    _report,
    _resume_out,
)

#: The bounds of --runs, --seed and --rerun: analysis.montecarlo's MAX_RUNS, MAX_SEED and
#: MAX_SAMPLE_SEED (a test holds them equal; that module is not imported to parse options).
RUNS_AT_MOST, SEED_AT_MOST, SAMPLE_SEED_AT_MOST = 1_000_000, 2**63 - 1, 2**32 - 1


def add_parser(commands) -> None:
    montecarlo = commands.add_parser("montecarlo", help="a Monte Carlo study over many samples")
    from mssr_drake.experiments.study_catalog import STUDY_DESCRIPTIONS

    montecarlo.add_argument("study", choices=list(STUDY_DESCRIPTIONS),
                            help="; ".join(f"{name}: {description}" for name, description
                                           in STUDY_DESCRIPTIONS.items()).replace("%", "%%"))
    montecarlo.add_argument("--runs", type=_int_at_least(1, RUNS_AT_MOST), default=20,
                            help=f"how many samples (default: 20, at most {RUNS_AT_MOST})")
    montecarlo.add_argument("--world", default=None,
                            help="navigation: random start/goal pairs in this SDF world's free "
                                 "space (a path existing on its true geometry) instead of "
                                 "random corridors")
    montecarlo.add_argument("--map", type=Path, default=None, metavar="MAP.yaml",
                            help="localization, and navigation with --world: the building's "
                                 "map (map_server YAML) the robot localizes on, the world "
                                 "(--world) being the building itself")
    montecarlo.add_argument("--global", dest="global_localization", action="store_true",
                            help="localization: the robot is not told where it starts")
    montecarlo.add_argument("--kidnap", action="store_true",
                            help="localization: each robot is carried 5-20 m on its way, "
                                 "without being told")
    _add_people(montecarlo)
    montecarlo.add_argument("--seed", type=_int_at_least(0, SEED_AT_MOST), default=0,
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
    montecarlo.add_argument("--rerun", type=_int_at_least(0, SAMPLE_SEED_AT_MOST),
                            metavar="SAMPLE_SEED", default=None,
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


def _cmd_montecarlo(args) -> int:
    from mssr_drake.analysis.dask_policy import dask_client
    from mssr_drake.analysis.montecarlo import (
        RecordLog,
        StudyInterrupted,
        local_executor,
        run_sample,
        run_study,
        start_worker_server,
        write_study,
    )

    if args.dask is None and args.rerun is None:
        # (its imports run while the study is set up here; the studies are all its own)
        start_worker_server(preload_main=False)
    from mssr_drake.experiments.studies import STUDIES
    from mssr_drake.scenario import load_scenario, scenario_to_text

    study = STUDIES[args.study]
    done = []
    if args.resume is not None:
        if args.overrides or args.scenario_file or args.scenario_name or args.rerun is not None \
                or args.world is not None or args.map is not None or args.global_localization \
                or args.kidnap or args.people is not None:
            raise UsageError("--resume runs the study's own scenario (DIR/scenario.yaml) and "
                             "samples: no --set, --scenario-file, --scenario-name, --rerun, "
                             "--world, --map, --global, --kidnap or --people")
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
        elif args.global_localization or args.kidnap:
            raise UsageError(f"mssr montecarlo {study.name}: --global and --kidnap are for the "
                             "localization study")
        elif args.map is not None and (study.name != "navigation" or args.world is None):
            raise UsageError(f"mssr montecarlo {study.name}: --map is for the localization "
                             "study, and the navigation study's --world (its building's map)")
        elif args.map is not None:
            _navigation_on_map_scenario(scenario, args)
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
        if args.people is not None:
            if study.name not in ("navigation", "localization"):
                raise UsageError(f"mssr montecarlo {study.name}: --people is for the "
                                 "navigation and localization studies")
            if scenario.world is None:
                raise UsageError(f"mssr montecarlo {study.name} --people: needs --world (a "
                                 "building for the people to walk in)")
            from mssr_drake.experiments.navigation import with_people

            with_people(scenario, args.people)
        if scenario.navigation.study_pairs:
            from mssr_drake.experiments.studies import check_room_for_pairs

            check_room_for_pairs(scenario)           # (a world too small: one line, now)
        runs, seed = args.runs, args.seed
        _prepare_out(args.out, args.overwrite)
    start = time.perf_counter()
    if args.rerun is not None:
        records = [run_sample(study.sample, scenario_to_text(scenario), 0, args.rerun)]
        _write_study_scenario(args.out, scenario)
        drawing = study.draw(scenario)
        summary = write_study(args.out, study.name, records, runs=1, seed=seed,
                              backend=f"this process, sample seed {args.rerun}", workers=1,
                              wall_s=time.perf_counter() - start, report=study.report,
                              settings=study.settings, diagram_svg=drawing)
        _report(args, summary, _study_lines(summary))
        return 0 if summary["succeeded"] == 1 else 1
    client = (dask_client(args.dask, security_file=args.dask_security,
                          insecure=args.dask_insecure)
              if args.dask else None)                           # (a bad address: no files)
    _write_study_scenario(args.out, scenario)        # first: what a resume needs
    # (a sample's diagram, drawn while the samples run: the study's own set-up is what its
    # workers wait for)
    drawer = ThreadPoolExecutor(max_workers=1, thread_name_prefix="mssr-draw")
    drawing = drawer.submit(study.draw, scenario)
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
        drawer.shutdown(wait=True)
    summary = write_study(args.out, study.name, records, runs=runs, seed=seed,
                          backend=backend, workers=workers, wall_s=time.perf_counter() - start,
                          report=study.report, settings=study.settings,
                          interrupted=stopped is not None, diagram_svg=drawing.result())
    if stopped is not None:
        print(f"mssr: {len(records)} of {runs} samples done; resume with "
              f"mssr montecarlo {study.name} --resume {args.out}", file=sys.stderr)
        raise stopped                   # exit 130 or 143; the folder stays marked unfinished
    _report(args, summary, _study_lines(summary))
    return 0 if summary["succeeded"] == runs else 1


def _write_study_scenario(out, scenario) -> None:
    """scenario.yaml: the study's scenario after every override, to rerun a sample with
    ``--scenario-file DIR/scenario.yaml --scenario-name study --rerun SEED``."""
    from mssr_drake.results import write_bytes_atomic
    from mssr_drake.scenario import scenario_to_text

    body = "".join("  " + line + "\n" for line in scenario_to_text(scenario).splitlines())
    write_bytes_atomic(out / "scenario.yaml", ("study:\n" + body).encode())


def _navigation_on_map_scenario(scenario, args) -> None:
    """The navigation study in a building localized on its map: random pairs of the world
    (--world), the robot tracking from its start on the map (--map)."""
    from mssr_drake.experiments.navigation import check_known_map, fit_map_to_known_map
    from mssr_drake.world import resolve_world_path

    resolve_world_path(str(args.world))              # (a missing world: one line, now)
    scenario.world = str(args.world)
    scenario.localization.map = str(args.map)
    scenario.localization.mode = "tracking"
    scenario.navigation.study_pairs = True
    check_known_map(scenario)
    fit_map_to_known_map(scenario)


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
