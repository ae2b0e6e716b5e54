"""`selfcal record --robot ROBOT.toml --output LOG.mcap [--seconds N]`: drivers -> log."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("record", help="record the robot's drivers into an MCAP log")
    p.add_argument("--robot", type=Path, required=True, help="robot file with [nav350]/[can]")
    p.add_argument("--output", type=Path, required=True, help="MCAP log to write")
    p.add_argument("--seconds", type=float, help="stop after this long (default: Ctrl-C)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from agent.recording import record, sources_for  # the drivers: imported only to record
    from contract.robotfile import RobotFileError, load_robot

    try:
        spec = load_robot(args.robot)
        for text in spec.warnings:
            print(f"selfcal: warning: {args.robot}: {text}", file=sys.stderr)
        sources = sources_for(spec)
    except (RobotFileError, ValueError) as exc:
        print(f"selfcal: bad input: {exc}", file=sys.stderr)
        return 2
    if not sources:
        print(
            "selfcal: bad input: the robot file configures no driver ([nav350], [can])",
            file=sys.stderr,
        )
        return 2
    stop = threading.Event()
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: stop.set())

    def show(counts: dict[str, int]) -> None:
        print("  ".join(f"{t}: {n}" for t, n in sorted(counts.items())), file=sys.stderr)

    counts = record(sources, args.output, stop, args.seconds, show)
    for source in sources:
        print(f"{source.name}: {source.stats()}")
    print(f"wrote {sum(counts.values())} messages to {args.output}: {counts}")
    return 0
