"""The subcommands of ``selfcal``: one module each (registered in agent/cli.py), and the
two helpers their parsers share."""

from __future__ import annotations

import argparse
import signal
import threading
from collections.abc import Callable


def documented_parser(
    subparsers: argparse._SubParsersAction, name: str, help_text: str, doc: str | None
) -> argparse.ArgumentParser:
    """A subcommand whose ``--help`` shows its module's docstring as written."""
    return subparsers.add_parser(
        name, help=help_text, description=doc, formatter_class=argparse.RawDescriptionHelpFormatter
    )


def standalone(
    prog: str,
    doc: str | None,
    add_arguments: Callable[[argparse.ArgumentParser], None],
    run: Callable[[argparse.Namespace], int],
    argv: list[str] | None,
) -> int:
    """A command module run on its own (``python -m agent.commands.NAME``)."""
    parser = argparse.ArgumentParser(prog=prog, description=(doc or "").splitlines()[0])
    add_arguments(parser)
    return run(parser.parse_args(argv))


def stop_on_signals() -> threading.Event:
    """An event SIGINT or SIGTERM sets (handlers only where signals can be: the main thread)."""
    stop = threading.Event()
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: stop.set())
    return stop
