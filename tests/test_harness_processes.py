"""The test harness's own process helpers: a child that hangs cannot hang the suite."""

from __future__ import annotations

import subprocess
import sys

import pytest

from tests.processes import read_line


def _child(code: str) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)


def test_read_line_returns_the_line_and_then_the_end():
    proc = _child("print('listening on 127.0.0.1:1234'); print('second')")
    try:
        assert read_line(proc) == "listening on 127.0.0.1:1234\n"
        assert read_line(proc) == "second\n"
        assert read_line(proc) == ""
    finally:
        proc.wait(30)


def test_a_child_silent_past_the_timeout_is_killed_and_named():
    proc = _child("import time; time.sleep(600)")
    with pytest.raises(AssertionError, match="printed no line in 1 s"):
        read_line(proc, timeout=1.0)
    assert proc.wait(30) != 0  # killed, not left running
