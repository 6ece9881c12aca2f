"""``mssr experiment fig5|fig11|fig12|fig13``: the paper's experiments, each with its
short summary (the pose-control and navigation lines serve ``mssr simulate`` and ``mssr
navigate`` too)."""

from mssr_drake.cli.common import (
    _add_bag,
    _add_meshcat,
    _add_out,
    _add_scenario_options,
    _count,
    _num,
    _pose_text,
    _prepare_out,
    _report,
)


def add_parser(commands) -> None:
    experiment = commands.add_parser("experiment", help="reproduce one of the paper's experiments")
    experiments = experiment.add_subparsers(dest="experiment", required=True, metavar="NAME")
    for name, text, live, run in (
            ("fig12", "fig. 12: Lyapunov control from (0,0,0) to (2,2,30/60/90°)", False,
             _cmd_fig12),
            ("fig11", "fig. 11: the trajectory each EKF configuration estimates on one run",
             False, _cmd_fig11),
            ("fig13", "fig. 13-14: navigation through the arch corridor on the 3D scan's map "
                      "(arch, arch+obstacle, arch_2d_only)", True, _cmd_fig13),
            ("fig5", "fig. 4-5: the 3D sweep in the arch corridor, its band, the 3D vs 2D map",
             False, _cmd_fig5)):
        figure = experiments.add_parser(name, help=text)
        _add_out(figure)
        if live:
            _add_meshcat(figure)
        if name == "fig13":
            _add_bag(figure, "each run")
        _add_scenario_options(figure, with_name=False)
        figure.set_defaults(run=run)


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
    summary = run_fig13(args.out, scenario_file=args.scenario_file, overrides=args.overrides,
                        bag=args.bag)
    runs = {r["name"]: r for r in summary["runs"]}
    ok = all(runs[n]["reached_goal"] and runs[n]["collisions"] == 0
             for n in ("arch", "arch+obstacle"))
    _report(args, summary, [
        "fig. 13-14 (navigation on the 3D scan's map): "
        + ("both arch runs reached the goal without a collision" if ok else
           "an arch run FAILED")] + [f"  {name}: {_navigation_line(r)}"
                                     for name, r in runs.items()])
    return 0 if ok else 1
