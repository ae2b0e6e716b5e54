"""Bounds for tests of real-time behaviour that a busy machine cannot break.

A loaded machine only makes things later: a test waits for a condition with a generous
deadline, and checks a count against what the elapsed time allows, never a count after a
fixed sleep nor an elapsed time in a tight window.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

GENEROUS_S = 30.0  # a deadline for what takes well under a second on a quiet machine


def until(condition: Callable[[], bool], timeout: float = GENEROUS_S) -> float:
    """Poll ``condition`` until it holds; the seconds it took (AssertionError past timeout)."""
    t0 = time.monotonic()
    while not condition():
        if time.monotonic() - t0 > timeout:
            raise AssertionError(f"not within {timeout} s")
        time.sleep(0.01)
    return time.monotonic() - t0


def most_attempts(elapsed: float, initial: float, maximum: float, per_try: float = 0.0) -> int:
    """The most attempts a back-off (``initial`` doubling up to ``maximum``, plus ``per_try``
    s each attempt takes at least) can make in ``elapsed`` s: more means no back-off."""
    attempts, spent, wait = 1, per_try, initial
    while spent + wait + per_try <= elapsed:
        spent += wait + per_try
        attempts += 1
        wait = min(2 * wait, maximum)
    return attempts


def collect(src: Any, topic: str, n: int, timeout: float = 10.0) -> list[Any]:
    """What a driver ``src`` delivers until ``n`` messages on ``topic`` (or ``timeout`` s)."""
    got: list[Any] = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and sum(m.topic == topic for m in got) < n:
        got += src.read(0.2)
    return got
