"""`selfcal` command line: one thin module per subcommand under agent/commands/.

Each command module exposes ``register(subparsers)``, which adds its parser and sets
``func`` to a callable taking the parsed args and returning the exit code.
Exit codes (``agent.states.ExitCode``): 0 done; 1 refused by the agent (trigger) or an
internal error; 2 bad input; 3 data not sufficient (no manoeuvre, no data recorded); 4 an
output not written (calibrate) or no answer from the agent (trigger, watch).
"""

from __future__ import annotations

import argparse
import atexit
import importlib
import os
import shutil
import sys
import tempfile

from agent.provenance import selfcal_version
from agent.states import ExitCode

COMMANDS = (
    "agent.commands.init",
    "agent.commands.doctor",
    "agent.commands.inspect",
    "agent.commands.calibrate",
    "agent.commands.simulate",
    "agent.commands.record",
    "agent.commands.fake_can",
    "agent.commands.fake_nav350",
    "agent.commands.manoeuvre",
    "agent.commands.trigger",
    "agent.commands.watch",
    "agent.commands.zenoh_acl",
    "agent.commands.agent",
    "agent.commands.demo",
    "agent.commands.fake_robot",
    "agent.commands.fleet",
    "agent.commands.router",
)


class DefaultsHelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Every optional argument's help ends with its default, unless it already names one."""

    def _get_help_string(self, action: argparse.Action) -> str:
        help_text = action.help or ""
        if "default" in help_text.lower() or action.default is argparse.SUPPRESS:
            return help_text
        if action.required or not action.option_strings:
            return help_text
        if action.default is None:
            return f"{help_text} (default: none)".strip()
        return super()._get_help_string(action) or ""


def _describe_all(parser: argparse.ArgumentParser) -> None:
    """The defaults formatter for ``parser``; options without help get one to carry it."""
    parser.formatter_class = DefaultsHelpFormatter
    for action in parser._actions:
        if action.help is None and action.option_strings:
            action.help = "(default: %(default)s)"
        if isinstance(action, argparse._SubParsersAction):
            for child in action.choices.values():
                _describe_all(child)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="selfcal", description="Self-calibration of wheel odometry and 2D laser pose."
    )
    parser.add_argument(
        "--version", action="version", version=f"selfcal {selfcal_version()}"
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(name).register(sub)
    _describe_all(parser)
    return parser


def _private_matplotlib_cache() -> None:
    """Keep matplotlib's font cache out of ~/.cache: a temporary MPLCONFIGDIR when unset."""
    if not os.environ.get("MPLCONFIGDIR"):
        directory = tempfile.mkdtemp(prefix="selfcal-mpl-")
        os.environ["MPLCONFIGDIR"] = directory
        atexit.register(shutil.rmtree, directory, ignore_errors=True)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    _private_matplotlib_cache()
    try:
        return int(args.func(args))
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 - a user sees one line, a developer the rest
        if os.environ.get("SELFCAL_DEBUG"):
            raise
        print(
            f"selfcal: internal error: {type(exc).__name__}: {exc} "
            "(a bug: set SELFCAL_DEBUG=1 for the traceback and report it)",
            file=sys.stderr,
        )
        return ExitCode.INTERNAL_ERROR


if __name__ == "__main__":
    sys.exit(main())
