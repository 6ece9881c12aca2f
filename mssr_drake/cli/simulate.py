"""``mssr simulate``: one pose-control run of a scenario."""

from mssr_drake.cli.common import (
    _add_out,
    _add_scenario_options,
    _pose_text,
    _prepare_out,
    _report,
)
from mssr_drake.cli.experiments import _pose_control_line
from mssr_drake.scenario import DEFAULT_SCENARIO_NAME


def add_parser(commands) -> None:
    simulate = commands.add_parser("simulate", help="one pose-control run of a scenario")
    _add_out(simulate)
    _add_scenario_options(simulate)
    simulate.set_defaults(run=_cmd_simulate)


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
