"""`selfcal record --robot ROBOT.toml --output LOG.mcap [--seconds N]`: drivers -> log."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from agent.argtypes import positive_float
from agent.commands import stop_on_signals
from agent.outputs import OutputError, check_file
from agent.states import ExitCode
from drivers.source import LogMessage, Source

# What to check when a driver delivered nothing, by source name.
CHECK = {
    "nav350": "is the laser powered and reachable at [nav350] host/port?",
    "can": "is the bus up and are [can] interface/channel (and the DBC ids) right?",
}


class CountingSource:
    """A Source that counts the messages it passed on (the recorder counts per topic)."""

    def __init__(self, source: Source) -> None:
        self.source = source
        self.name = source.name
        self.delivered = 0

    def start(self) -> None:
        self.source.start()

    def read(self, timeout: float) -> list[LogMessage]:
        messages = self.source.read(timeout)
        self.delivered += len(messages)
        return messages

    def stop(self) -> None:
        self.source.stop()

    def stats(self) -> dict[str, int]:
        return self.source.stats()


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("record", help="record the robot's drivers into an MCAP log")
    p.add_argument("--robot", type=Path, required=True, help="robot file with [nav350]/[can]")
    p.add_argument("--output", type=Path, required=True, help="MCAP log to write")
    p.add_argument(
        "--seconds",
        type=positive_float,
        help="stop after this long, s (default: at Ctrl-C or SIGTERM)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from agent.recording import record, sources_for
    from agent.robotfile import RobotFileError, load_robot

    try:
        check_file(args.output)
    except OutputError as exc:
        print(f"selfcal: bad output: {exc}", file=sys.stderr)
        return ExitCode.BAD_INPUT
    try:
        spec = load_robot(args.robot)
        for text in spec.warnings:
            print(f"selfcal: warning: {args.robot}: {text}", file=sys.stderr)
        sources = sources_for(spec)
    except (RobotFileError, ValueError) as exc:
        print(f"selfcal: bad input: {exc}", file=sys.stderr)
        return ExitCode.BAD_INPUT
    if not sources:
        print(
            "selfcal: bad input: the robot file configures no driver ([nav350], [can])",
            file=sys.stderr,
        )
        return ExitCode.BAD_INPUT
    stop = stop_on_signals()

    def show(counts: dict[str, int]) -> None:
        print("  ".join(f"{t}: {n}" for t, n in sorted(counts.items())), file=sys.stderr)

    counting = [CountingSource(source) for source in sources]
    counts = record(counting, args.output, stop, args.seconds, show)
    for source in counting:
        print(f"{source.name}: {source.stats()}")
    print(f"wrote {sum(counts.values())} messages to {args.output}: {counts}")
    silent = [source for source in counting if source.delivered == 0]
    for source in silent:
        hint = CHECK.get(source.name.split(".")[0], "is the sensor connected and configured?")
        counted = ", ".join(f"{k} {v}" for k, v in source.stats().items() if v)
        seen = f" ({counted})" if counted else ""
        print(f"selfcal: {source.name} delivered no messages{seen}: {hint}", file=sys.stderr)
    if silent and not counts:
        args.output.unlink(missing_ok=True)
        print(f"selfcal: nothing was recorded; removed the empty {args.output}", file=sys.stderr)
    return ExitCode.NO_DATA if silent else 0
