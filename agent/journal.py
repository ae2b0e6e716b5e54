"""Logging setup for the daemon: journald priority prefixes under systemd, plain otherwise.

Under systemd, stderr is a stream to journald and ``$JOURNAL_STREAM`` holds its
``device:inode``; a line starting ``<N>`` is logged at syslog priority N. When stderr is
that stream every line (a traceback's too) gets the prefix and no timestamp (the journal
has its own); otherwise lines are ``time level logger: message``.
"""

from __future__ import annotations

import logging
import os
import sys
from typing import TextIO

ENV_JOURNAL_STREAM = "JOURNAL_STREAM"

LEVELS = {
    "debug": logging.DEBUG,
    "info": logging.INFO,
    "warning": logging.WARNING,
    "error": logging.ERROR,
    "critical": logging.CRITICAL,
}


def syslog_priority(levelno: int) -> int:
    """The syslog priority of a logging level: critical 2, error 3, warning 4, info 6, debug 7."""
    if levelno >= logging.CRITICAL:
        return 2
    if levelno >= logging.ERROR:
        return 3
    if levelno >= logging.WARNING:
        return 4
    if levelno >= logging.INFO:
        return 6
    return 7


class JournalFormatter(logging.Formatter):
    """``<priority>logger: message``, the prefix repeated on every line."""

    def __init__(self) -> None:
        super().__init__("%(name)s: %(message)s")

    def format(self, record: logging.LogRecord) -> str:
        prefix = f"<{syslog_priority(record.levelno)}>"
        return "\n".join(prefix + line for line in super().format(record).splitlines())


def stderr_is_journal(stream: TextIO | None = None) -> bool:
    """True when ``$JOURNAL_STREAM`` names the device and inode of ``stream`` (stderr)."""
    value = os.environ.get(ENV_JOURNAL_STREAM, "")
    dev, _, ino = value.partition(":")
    try:
        st = os.fstat((sys.stderr if stream is None else stream).fileno())
        return (st.st_dev, st.st_ino) == (int(dev), int(ino))
    except (ValueError, OSError, AttributeError):
        return False


def setup_logging(level: str = "info") -> None:
    """Configure the root logger for the daemon (replacing earlier handlers).

    ``level`` is one of debug, info, warning, error, critical (any case).
    """
    try:
        levelno = LEVELS[level.lower()]
    except KeyError:
        raise ValueError(f"unknown log level {level!r}; use one of {', '.join(LEVELS)}") from None
    for stream in (sys.stdout, sys.stderr):
        reconfigure = getattr(stream, "reconfigure", None)
        if reconfigure is not None:
            reconfigure(line_buffering=True)
    handler = logging.StreamHandler(sys.stderr)  # flushes after every record
    if stderr_is_journal():
        handler.setFormatter(JournalFormatter())
    else:
        handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    root = logging.getLogger()
    for old in root.handlers[:]:
        root.removeHandler(old)
        old.close()
    root.addHandler(handler)
    root.setLevel(levelno)
    logging.captureWarnings(True)
