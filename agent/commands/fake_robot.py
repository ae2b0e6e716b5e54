"""`selfcal fake-robot --log SIM.mcap --robot ROBOT.toml`: a log played as one robot.

One process, one clock: the log's joints as CAN frames (socketcand protocol) and its scans
as a NAV350 (CoLa over TCP), both on 127.0.0.1, timed so that a joint sample and a scan
with equal log stamps go out at the same moment. The log's first message plays at
``--start-at`` (epoch s; default: 3 s from now). Before and after the log the robot is
parked (``--hold``, the default): joints hold their value, the laser its scan's ranges
with fresh stamps; ``--no-hold`` stops both sensors together at the log's end and exits.
A robot file with ``[lasers]`` gets a NAV350 per laser, each playing its laser's scans
(the first on ``--nav350-port``, the others on free ports: ``nav350_ports`` in the ready
file). Prints the listening ports, and writes them to ``--ready-file`` as JSON when asked. Also
runnable as ``python -m agent.commands.fake_robot``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

from agent.commands import documented_parser, standalone, stop_on_signals
from agent.states import ExitCode
from contract.files import atomic_write

DEFAULT_NAV350_PORT = 2111
DEFAULT_CAN_PORT = 29536


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--log", type=Path, required=True, help="MCAP log to play (joints + scans)")
    p.add_argument("--robot", type=Path, required=True, help="robot file: joints, topics, [can]")
    p.add_argument("--nav350-port", type=int, default=DEFAULT_NAV350_PORT, help="0: any free")
    p.add_argument("--can-port", type=int, default=DEFAULT_CAN_PORT, help="0: any free")
    p.add_argument("--channel", default="can0", help="CAN channel name clients open")
    p.add_argument("--framing", choices=("cola-a", "cola-b"), default="cola-a")
    p.add_argument("--start-at", type=float, help="epoch s at which the log starts playing")
    p.add_argument(
        "--hold",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="after the log, stay parked (default) or stop both sensors and exit",
    )
    p.add_argument("--clock-start-ms", type=int, default=0, help="NAV350 clock at the log start")
    p.add_argument("--drift-ppm", type=float, default=0.0, help="NAV350 clock rate error")
    p.add_argument("--ready-file", type=Path, help="write the ports and times here as JSON")


def register(sub: argparse._SubParsersAction) -> None:
    p = documented_parser(
        sub, "fake-robot", "play a log as one robot: fake NAV350 + fake CAN bus on one clock",
        __doc__,
    )
    add_arguments(p)
    p.set_defaults(func=run)


def _write_ready(path: Path, info: dict[str, Any]) -> None:
    atomic_write(path, json.dumps(info, indent=1) + "\n")


def run(args: argparse.Namespace) -> int:
    from agent.robotfile import RobotFileError, load_robot
    from contract.mcap_reader import LogError
    from drivers.sim.virtual_robot import VirtualRobot

    for name in ("nav350_port", "can_port"):
        port = getattr(args, name)
        if not 0 <= port <= 65535:
            flag = "--" + name.replace("_", "-")
            print(f"selfcal: bad input: {flag} {port} is outside 0..65535", file=sys.stderr)
            return ExitCode.BAD_INPUT
    try:
        spec = load_robot(args.robot)
        same = ("nav350_port", "can_port", "channel", "framing", "start_at", "hold",
                "clock_start_ms", "drift_ppm")  # the options named as VirtualRobot's arguments
        robot = VirtualRobot(
            args.log, spec, base_dir=args.robot.parent, **{k: getattr(args, k) for k in same}
        )
        robot.start()
    except (RobotFileError, LogError, ValueError) as exc:
        print(f"selfcal: bad input: {exc}", file=sys.stderr)
        return ExitCode.BAD_INPUT
    except OSError as exc:
        print(f"selfcal: cannot listen: {exc}", file=sys.stderr)
        return ExitCode.BAD_INPUT
    stop = stop_on_signals()
    try:
        info = {**robot.info(), "pid": os.getpid(), "log": str(args.log)}
        if args.ready_file is not None:
            _write_ready(args.ready_file, info)
        navs = info.get("nav350_ports", {})  # [lasers]: a NAV350 per laser
        where = ", ".join(f"{n} 127.0.0.1:{p}" for n, p in navs.items())
        print(
            f"fake-robot: NAV350 on {where or '127.0.0.1:' + str(info['nav350_port'])} "
            f"({args.framing}), "
            f"CAN socketcand on 127.0.0.1:{info['can_port']} channel {args.channel}; "
            f"{info['scans']} scans and {info['joint_samples']} joint samples play from "
            f"{info['start_at']:.3f} to {info['end_at']:.3f} (epoch s)",
            flush=True,
        )
        robot.wait(stop)
    finally:
        robot.stop()
    print(
        f"fake-robot: stopped; {robot.samples_sent} joint samples sent, "
        f"NAV350 {dict(robot.nav350.stats) if robot.nav350 else {}}",
        flush=True,
    )
    return ExitCode.OK


def main(argv: list[str] | None = None) -> int:
    return standalone("fake-robot", __doc__, add_arguments, run, argv)


if __name__ == "__main__":
    sys.exit(main())
