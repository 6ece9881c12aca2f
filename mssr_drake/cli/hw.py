"""``mssr hw probe|run|replay|emulate``: the real robot's serial devices."""

import sys
import time

from mssr_drake.cli.common import (
    UsageError,
    _add_bag,
    _add_map_options,
    _add_meshcat,
    _add_out,
    _add_scenario_options,
    _baud,
    _positive_int,
    _prepare_out,
    _report,
    _seconds,
)
from mssr_drake.scenario import DEVICE_NAMES


def add_parser(commands) -> None:
    hw = commands.add_parser("hw", help="the real robot's serial devices")
    hw_commands = hw.add_subparsers(dest="hw_command", required=True, metavar="COMMAND")
    probe = hw_commands.add_parser("probe", help="read a few readings from one device")
    probe.add_argument("device", choices=DEVICE_NAMES)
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
    run.add_argument("--realtime-priority", action="store_true",
                     help="run the control loop at a real-time priority (SCHED_FIFO 20) where "
                          "this user may have one (root, CAP_SYS_NICE or an rtprio limit), "
                          "else nice -10, else as it is: summary.json's scheduling says which")
    run.add_argument("--record", default=None, metavar="FILE",
                     help="keep every port's bytes in FILE (append-only; mssr hw replay)")
    _add_map_options(run)
    _add_bag(run)
    _add_out(run)
    _add_meshcat(run)
    _add_scenario_options(run)
    run.set_defaults(run=_cmd_hw_run)
    replay = hw_commands.add_parser("replay", help="a recorded run through the same diagram")
    replay.add_argument("recording", help="the FILE of mssr hw run --record")
    _add_bag(replay, "the replayed run")
    _add_out(replay)
    replay.set_defaults(run=_cmd_hw_replay)
    emulate = hw_commands.add_parser(
        "emulate", help="stand in for one device on a pseudo-terminal (prints its path)")
    emulate.add_argument("device", choices=[*DEVICE_NAMES, "robot"],
                         help="one device (fixed readings), or robot: all six driven by a "
                              "simulated robot in the scenario's world (prints the hardware "
                              "keys for --set)")
    emulate.add_argument("--seconds", type=_seconds, default=0.0,
                         help="stop after this long (default: until Ctrl-C)")
    _add_scenario_options(emulate)
    emulate.set_defaults(run=_cmd_hw_emulate)


def _cmd_hw_probe(args) -> int:
    from mssr_drake.experiments.devices import ProbeError, probe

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
    from mssr_drake.experiments.hardware import run_hardware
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
        summary = run_hardware(scenario, args.out, record=args.record, bag=args.bag,
                               priority=args.realtime_priority)
    except RecordError as e:
        raise UsageError(str(e)) from None
    summary.pop("estimates")
    _report(args, summary, [_hardware_line(summary)])
    return 0 if summary["reached_goal"] else 1


def _cmd_hw_replay(args) -> int:
    from mssr_drake.experiments.hardware import replay_recording
    from mssr_drake.hw.record import RecordError

    _prepare_out(args.out, args.overwrite)
    try:
        summary = replay_recording(args.recording, args.out, bag=args.bag)
    except (RecordError, OSError) as e:
        raise UsageError(str(e)) from None
    summary.pop("estimates")
    _report(args, summary, [_hardware_line(summary)])
    return 0 if summary["reached_goal"] else 1      # (the run's own verdict, as hw run's)


def _hardware_line(summary: dict) -> str:
    end = summary["final_estimate"]
    return (f"{summary['command']}: {'reached the goal' if summary['reached_goal'] else 'ended'}"
            f" ({summary['ended']}) after {summary['time_s']:.1f} s; last estimate "
            + (f"({end[0]:.3f} m, {end[1]:.3f} m, {end[2]:.3f} rad)" if end else "none"))


def _cmd_hw_emulate(args) -> int:
    from mssr_drake.experiments.devices import make_emulator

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
