"""``mssr world from-map``: a ROS map_server map made into an SDF world."""

from pathlib import Path

from mssr_drake.cli.common import (
    _add_out,
    _metres,
    _nonnegative_int,
    _prepare_out,
    _report,
    _share,
)


def add_parser(commands) -> None:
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
