"""`selfcal fake-can`: a fake robot's CAN bus, served by socketcand on 127.0.0.1.

Publishes a ``/joint_states`` log's wheel and steering angles as the robot's frames at
their recorded rate (25 Hz) and/or replays a recorded CAN log (candump ``.log``, ``.asc``,
``.blf``). Point the driver at it with ``[can] interface = "socketcand"``,
``host = "127.0.0.1"``, ``port = PORT``, ``channel = "can0"``.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any

from agent.commands import documented_parser
from agent.states import ExitCode

if TYPE_CHECKING:
    from drivers.can.config import CanConfig
    from drivers.can.socketcand import SocketcandServer

DEFAULT_PORT = 29536


def register(subparsers: Any) -> None:
    p = documented_parser(
        subparsers, "fake-can", "serve a fake robot's CAN bus (socketcand protocol) on 127.0.0.1",
        __doc__,
    )
    p.add_argument("--log", type=Path, help="MCAP log whose /joint_states to publish")
    p.add_argument("--candump", type=Path, help="CAN log to replay (.log, .asc, .blf, .mcap)")
    p.add_argument("--robot", type=Path, help="robot file: its [can] layout and joint names")
    p.add_argument("--joints", default="front_wheel,steering", help="wheel,steering joint names")
    p.add_argument("--port", type=int, default=DEFAULT_PORT, help="TCP port (0: any free one)")
    p.add_argument("--channel", default="can0", help="channel name clients open")
    p.add_argument("--speed", type=float, default=1.0, help="times real time (inf: at once)")
    p.add_argument("--start", type=int, default=0, help="first joint sample to publish")
    p.add_argument("--count", type=int, default=None, help="number of joint samples")
    p.add_argument("--counter-start", type=int, default=0, help="encoder counter offset")
    p.add_argument("--loop", action="store_true", help="repeat until stopped")
    p.add_argument("--no-wait", action="store_true", help="do not wait for a first client")
    p.set_defaults(func=run)


def _config(args: argparse.Namespace) -> tuple[CanConfig, tuple[str, str]]:
    from agent.robotfile import load_robot
    from contract.robotfile import RobotFileError
    from drivers.can.config import parse_can_section, with_dbc

    names = tuple(args.joints.split(","))
    if args.robot is None:
        if len(names) != 2 or not all(names):
            raise RobotFileError(f"--joints must be two names, wheel,steering; got {args.joints!r}")
        return parse_can_section({}), (names[0], names[1])
    spec = load_robot(args.robot)
    for text in spec.warnings:
        print(f"fake-can: warning: {args.robot}: {text}", file=sys.stderr)
    config = with_dbc(spec.can or parse_can_section({}, model=spec.model))
    joints = tuple(spec.joints[role] for role in config.roles)
    if len(joints) != 2:  # the log's joint states drive two joints (wheel, steering)
        raise RobotFileError(
            f"{args.robot}: fake-can drives two CAN joints, the robot has {len(joints)}"
        )
    return config, (joints[0], joints[1])


def _publish_log(
    server: SocketcandServer,
    args: argparse.Namespace,
    config: CanConfig,
    names: tuple[str, str],
    stop: threading.Event,
) -> None:
    from drivers.can.config import load_dbc
    from drivers.can.fake import JointFrameEncoder, joint_arrays, publish

    stamps, wheel, steering = joint_arrays(str(args.log), names)
    end = None if args.count is None else args.start + args.count
    part = slice(args.start, end)
    encoder = JointFrameEncoder(config, load_dbc(config), counter_start=args.counter_start)
    while not stop.is_set():
        publish(
            server, encoder, stamps[part], wheel[part], steering[part], speed=args.speed, stop=stop
        )
        if not args.loop:
            break
        encoder.counter_start, _ = encoder.wheel_raw(float(wheel[part][-1]))
        encoder.counter_start -= round(float(wheel[part][0]) / config.wheel.rad_per_count)


def _replay(server: SocketcandServer, args: argparse.Namespace, stop: threading.Event) -> None:
    from drivers.can.replay import read_frames, replay

    while not stop.is_set():
        replay(server, read_frames(args.candump), speed=args.speed, stop=stop)
        if not args.loop:
            break


def run(args: argparse.Namespace) -> int:
    from contract.mcap_reader import LogError
    from contract.robotfile import RobotFileError
    from drivers.can.config import load_dbc
    from drivers.can.fake import joint_arrays
    from drivers.can.replay import ReplayError, read_frames
    from drivers.can.socketcand import SocketcandServer

    if args.log is None and args.candump is None:
        print("fake-can: give --log and/or --candump", file=sys.stderr)
        return ExitCode.BAD_INPUT
    if not args.speed > 0:
        print(f"fake-can: --speed must be positive, got {args.speed}", file=sys.stderr)
        return ExitCode.BAD_INPUT
    try:
        config, names = _config(args)
        load_dbc(config)
        if args.log is not None:
            joint_arrays(str(args.log), names)  # fail early on a bad log
        if args.candump is not None:
            next(iter(read_frames(args.candump)), None)
        server = SocketcandServer("127.0.0.1", args.port, args.channel)
    except (RobotFileError, LogError, ReplayError, OSError) as exc:
        print(f"fake-can: {exc}", file=sys.stderr)
        return ExitCode.BAD_INPUT
    stop = threading.Event()
    previous = {}
    if threading.current_thread() is threading.main_thread():
        previous = {
            s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGTERM, signal.SIGINT)
        }
    errors: list[str] = []

    def guarded(target: Callable[[], None]) -> None:
        try:
            target()
        except Exception as exc:  # noqa: BLE001 - reported, then the command ends
            errors.append(f"{type(exc).__name__}: {exc}")
            stop.set()

    with server:
        print(f"fake-can: socketcand on 127.0.0.1:{server.port} channel {args.channel}", flush=True)
        try:
            while not args.no_wait and not stop.is_set() and not server.wait_for_client(0.5):
                pass
            jobs: list[Callable[[], None]] = []
            if args.log is not None:
                jobs.append(partial(_publish_log, server, args, config, names, stop))
            if args.candump is not None:
                jobs.append(partial(_replay, server, args, stop))
            threads = [threading.Thread(target=guarded, args=(job,), daemon=True) for job in jobs]
            for t in threads:
                t.start()
            for t in threads:
                while t.is_alive():
                    t.join(0.5)
        finally:
            stop.set()
            for s, handler in previous.items():
                signal.signal(s, handler)
    for e in errors:
        print(f"fake-can: {e}", file=sys.stderr)
    print(f"fake-can: done, {server.counts['frames_out']} frames sent", flush=True)
    return 1 if errors else 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="fake-can")
    sub = parser.add_subparsers(dest="command", required=True)
    register(sub)
    return run(parser.parse_args(["fake-can", *(argv if argv is not None else sys.argv[1:])]))


if __name__ == "__main__":
    sys.exit(main())
