"""`selfcal agent --robot ROBOT.toml [--state-dir DIR]`: the daemon that runs on the robot."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from pathlib import Path

from agent.states import ExitCode


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "agent",
        help="run the on-robot agent: record, detect the manoeuvre, calibrate, publish",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--robot", type=Path, required=True, help="robot file (TOML)")
    p.add_argument(
        "--state-dir",
        type=Path,
        default=None,
        help="state directory (history, current calibration, logs); "
        "default: [agent] state_dir of the robot file, else /var/lib/selfcal",
    )
    p.add_argument(
        "--zenoh-listen",
        action="append",
        default=None,
        metavar="ENDPOINT",
        help="Zenoh endpoint to listen on instead of the robot file's (repeatable)",
    )
    p.add_argument(
        "--log-level",
        default="info",
        choices=("debug", "info", "warning", "error"),
        help="journal verbosity",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from agent.journal import setup_logging

    setup_logging(args.log_level)
    from agent.robotfile import RobotFileError, load_robot

    try:
        spec = load_robot(args.robot)
        from agent.settings import agent_settings

        settings = agent_settings(spec, args.state_dir)
        from agent.recording import sources_for

        sources = sources_for(spec)
    except (RobotFileError, ValueError) as exc:
        print(f"selfcal: bad input: {exc}", file=sys.stderr)
        return ExitCode.BAD_INPUT
    for warning in getattr(spec, "warnings", ()):
        print(f"selfcal: warning: {warning}", file=sys.stderr)
    if not sources:
        print(
            "selfcal: bad input: the robot file configures no driver ([nav350], [can])",
            file=sys.stderr,
        )
        return ExitCode.BAD_INPUT
    try:
        import zenoh

        from agent.zenoh_config import session_config

        zenoh_table = dict(spec.sections.get("zenoh", {}))
        if spec.zenoh.config is not None:
            zenoh_table["config"] = str(spec.zenoh.config)  # resolved against the robot file
        if args.zenoh_listen:
            zenoh_table.pop("config", None)
            zenoh_table["listen"] = list(args.zenoh_listen)
        config = session_config(zenoh_table)
    except ValueError as exc:
        print(f"selfcal: bad input: {exc}", file=sys.stderr)
        return ExitCode.BAD_INPUT

    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())

    from agent.api import FleetInterface
    from agent.daemon import Agent

    session = zenoh.open(config)
    try:

        def fleet(agent: Agent) -> FleetInterface:
            return FleetInterface(
                session,
                spec.robot_id,
                on_trigger=agent.submit,
                current=lambda: agent.store.current,
                history=agent.store.history,
                max_seconds=settings.max_request_s,
                watch=lambda limit: agent.watch.store.recent(limit),
            )

        agent = Agent(spec, args.robot, settings, sources, fleet=fleet)
        return agent.run(stop)
    finally:
        session.close()
