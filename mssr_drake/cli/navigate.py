"""``mssr navigate``: scan, map, plan and drive to a goal with the EKF in the loop."""

import sys

from mssr_drake.cli.common import (
    _add_bag,
    _add_map_options,
    _add_meshcat,
    _add_out,
    _add_people,
    _add_scenario_options,
    _pose,
    _pose_text,
    _prepare_out,
    _report,
)
from mssr_drake.cli.experiments import _navigation_line


def add_parser(commands) -> None:
    navigate = commands.add_parser(
        "navigate", help="scan, map, plan and drive to a goal with the EKF in the loop")
    navigate.add_argument("--world", default=None,
                          help="an SDF world (a path, or a name in models/worlds/); default: "
                               "the scenario's")
    navigate.add_argument("--start", type=_pose, default=None, metavar="x,y,theta_deg",
                          help="the start pose (default: the scenario's)")
    navigate.add_argument("--goal", type=_pose, default=None, metavar="x,y,theta_deg",
                          help="the goal pose (default: the scenario's)")
    _add_people(navigate)
    _add_map_options(navigate)
    _add_bag(navigate)
    _add_out(navigate)
    _add_meshcat(navigate)
    from mssr_drake.scenario import DEFAULT_NAVIGATION_SCENARIO

    _add_scenario_options(navigate, default_name=DEFAULT_NAVIGATION_SCENARIO)
    navigate.set_defaults(run=_cmd_navigate)


def _cmd_navigate(args) -> int:
    from mssr_drake.experiments.map_localization import localization_line
    from mssr_drake.experiments.navigation import run_navigate

    _prepare_out(args.out, args.overwrite)
    summary = run_navigate(args.out, world=args.world, start=args.start, goal=args.goal,
                           map=args.map, localize=args.localize,
                           scenario_file=args.scenario_file,
                           scenario_name=args.scenario_name,
                           overrides=args.overrides, people=args.people, bag=args.bag)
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
