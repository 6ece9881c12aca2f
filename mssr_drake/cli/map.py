"""``mssr map``: one stationary 3D sweep into a navigation map."""

from pathlib import Path

from mssr_drake.cli.common import (
    _add_bag,
    _add_meshcat,
    _add_out,
    _add_scenario_options,
    _pose,
    _pose_text,
    _prepare_out,
    _report,
)


def add_parser(commands) -> None:
    mapping = commands.add_parser("map", help="one stationary 3D sweep into a navigation map")
    mapping.add_argument("--world", required=True,
                         help="an SDF world (a path, or a name in models/worlds/)")
    mapping.add_argument("--pose", type=_pose, required=True, metavar="x,y,theta_deg",
                         help="where the robot stands: x [m], y [m], heading [deg]")
    _add_bag(mapping, "the sweep")
    _add_out(mapping)
    _add_meshcat(mapping)
    _add_scenario_options(mapping)
    mapping.set_defaults(run=_cmd_map)


def _cmd_map(args) -> int:
    from mssr_drake.experiments.mapping import run_map

    _prepare_out(args.out, args.overwrite)
    summary = run_map(args.out, world=args.world, pose_deg=args.pose,
                      scenario_file=args.scenario_file, scenario_name=args.scenario_name,
                      overrides=args.overrides, bag=args.bag)
    _report(args, summary, [
        f"map of {Path(summary['world']).name} from {_pose_text(summary['pose'])}: "
        f"{summary['points']} points from {summary['frames']} frames, "
        f"{summary['points_in_band']} in the band {summary['height_band_m'][0]:g}-"
        f"{summary['height_band_m'][1]:g} m",
        f"  {summary['grid_shape'][0]} x {summary['grid_shape'][1]} cells of "
        f"{summary['resolution_m']:g} m: {summary['occupied_cells']} occupied, "
        f"{summary['free_cells']} free, {summary['unknown_cells']} unknown"])
    return 0
