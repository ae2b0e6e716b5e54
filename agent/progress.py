"""Progress of long steps: tqdm bars on a terminal, plain lines elsewhere.

Under systemd, in a pipe or a log file, bars are unreadable; there the same
``progress(stage, done, total)`` calls print lines such as ``match 40/71 (3.2 s)`` to
stderr, at most one every ``interval`` seconds, plus one when a stage completes.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import TextIO

from tqdm import tqdm


class LineProgress:
    """A ``progress(stage, done, total)`` callable printing rate-limited lines to a stream."""

    def __init__(
        self,
        stream: TextIO | None = None,
        interval: float = 2.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.stream = stream
        self.interval = interval
        self.clock = clock
        self._started: dict[str, float] = {}
        self._completed: set[str] = set()
        self._last = -float("inf")

    def __call__(self, stage: str, done: int, total: int) -> None:
        now = self.clock()
        complete = total > 0 and done >= total
        if complete and stage in self._completed:
            return
        if stage in self._completed:  # the stage runs again (a second pass): a new clock
            self._completed.discard(stage)
            self._started.pop(stage, None)
        started = self._started.setdefault(stage, now)
        if not complete and now - self._last < self.interval:
            return
        if complete:
            self._completed.add(stage)
        self._last = now
        stream = self.stream or sys.stderr
        print(f"{stage} {min(done, total)}/{total} ({now - started:.1f} s)", file=stream)
        stream.flush()

    def close(self) -> None:
        self._started.clear()
        self._completed.clear()


class TerminalProgress:
    """One tqdm bar per stage on a terminal; ``LineProgress`` lines when stderr is not one."""

    def __init__(self, tty: bool | None = None, interval: float = 2.0) -> None:
        self.tty = sys.stderr.isatty() if tty is None else tty
        self._lines = None if self.tty else LineProgress(interval=interval)
        self._bars: dict[str, tqdm] = {}

    def __call__(self, stage: str, done: int, total: int) -> None:
        if self._lines is not None:
            self._lines(stage, done, total)
            return
        bar = self._bars.get(stage)
        if bar is None:
            bar = self._bars[stage] = tqdm(total=total, desc=stage, unit="step", leave=False)
        bar.n = min(done, total)
        bar.refresh()

    def close(self) -> None:
        if self._lines is not None:
            self._lines.close()
        for bar in self._bars.values():
            bar.close()
        self._bars.clear()
