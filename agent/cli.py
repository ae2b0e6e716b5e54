"""`selfcal` command line: one thin module per subcommand under agent/commands/.

Each command module exposes ``register(subparsers)``, which adds its parser and sets
``func`` to a callable taking the parsed args and returning the exit code.
Exit codes: 0 done, 2 bad input, 3 data not sufficient to calibrate.
"""

from __future__ import annotations

import argparse
import importlib
import sys

COMMANDS = (
    "agent.commands.calibrate",
    "agent.commands.simulate",
    "agent.commands.record",
    "agent.commands.fake_can",
    "agent.commands.fake_nav350",
    "agent.commands.fake_robot",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="selfcal", description="Self-calibration of wheel odometry and 2D laser pose."
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
