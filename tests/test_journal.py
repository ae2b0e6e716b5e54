"""Daemon logging: journald priority prefixes when stderr is the journal stream."""

from __future__ import annotations

import os
import re
import select
import subprocess
import sys
from pathlib import Path

import pytest

from agent.journal import setup_logging, syslog_priority

ROOT = Path(__file__).resolve().parents[1]

CHILD = """
import logging, sys
from agent.journal import setup_logging
setup_logging(sys.argv[1])
log = logging.getLogger("selfcal.t")
log.debug("d")
log.info("i")
log.warning("w")
log.error("e")
log.critical("c")
try:
    1 / 0
except ZeroDivisionError:
    log.exception("boom")
"""


def run_child(level: str, journal_stream: str | None) -> list[str]:
    """Run CHILD with stderr on a pipe; journal_stream "pipe" names that pipe's dev:ino."""
    read_fd, write_fd = os.pipe()
    env = {k: v for k, v in os.environ.items() if k != "JOURNAL_STREAM"}
    env["PYTHONPATH"] = str(ROOT)
    if journal_stream == "pipe":
        st = os.fstat(write_fd)
        env["JOURNAL_STREAM"] = f"{st.st_dev}:{st.st_ino}"
    elif journal_stream is not None:
        env["JOURNAL_STREAM"] = journal_stream
    with os.fdopen(read_fd, encoding="utf-8") as reader:
        try:
            proc = subprocess.Popen([sys.executable, "-c", CHILD, level], env=env, stderr=write_fd)
        finally:
            os.close(write_fd)
        text = reader.read()
    assert proc.wait(timeout=60) == 0, text
    return text.splitlines()


def test_priority_prefixes_on_the_journal_stream() -> None:
    lines = run_child("debug", "pipe")
    assert lines[:6] == [
        "<7>selfcal.t: d",
        "<6>selfcal.t: i",
        "<4>selfcal.t: w",
        "<3>selfcal.t: e",
        "<2>selfcal.t: c",
        "<3>selfcal.t: boom",
    ]
    assert lines[6] == "<3>Traceback (most recent call last):"
    assert lines[-1] == "<3>ZeroDivisionError: division by zero"
    assert all(line.startswith("<3>") for line in lines[6:])  # every line of a traceback


def test_plain_timestamped_lines_without_journal() -> None:
    lines = run_child("info", None)
    stamp = r"\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d{3}"
    assert re.fullmatch(stamp + r" INFO selfcal\.t: i", lines[0]), lines
    assert re.fullmatch(stamp + r" WARNING selfcal\.t: w", lines[1]), lines
    assert re.fullmatch(stamp + r" CRITICAL selfcal\.t: c", lines[3]), lines
    assert not any(line.startswith("<") for line in lines)
    assert not any(line.endswith(": d") for line in lines)  # below the level


def test_journal_stream_of_another_file_is_ignored() -> None:
    """$JOURNAL_STREAM inherited while stderr was redirected elsewhere: no prefixes."""
    lines = run_child("warning", "1:2")
    assert lines[0].endswith("WARNING selfcal.t: w") and not lines[0].startswith("<")
    assert not any(line.endswith(": i") for line in lines)


CHATTY = """
import logging, sys
from agent.journal import setup_logging
setup_logging()
print("out", flush=False)
logging.getLogger("x").info("err")
sys.stdin.readline()
"""


def test_lines_arrive_while_the_process_runs() -> None:
    """Line-buffered stdout and stderr: each line is readable before the process exits."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop("PYTHONUNBUFFERED", None)
    proc = subprocess.Popen(
        [sys.executable, "-c", CHATTY],
        env=env,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    assert proc.stdin and proc.stdout and proc.stderr
    try:
        for stream, expected in ((proc.stdout, b"out\n"), (proc.stderr, b"x: err\n")):
            ready, _, _ = select.select([stream], [], [], 15)
            assert ready, f"no line on {expected!r} while running"
            assert os.read(stream.fileno(), 4096).endswith(expected)
        assert proc.poll() is None
    finally:
        proc.stdin.close()
        proc.wait(timeout=30)


def test_syslog_priorities() -> None:
    assert [syslog_priority(n) for n in (50, 40, 30, 20, 10, 5, 45, 25)] == [2, 3, 4, 6, 7, 7, 3, 6]


def test_unknown_level_is_refused() -> None:
    with pytest.raises(ValueError, match="verbose"):
        setup_logging("verbose")
