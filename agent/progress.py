"""Progress bars for long steps on a terminal (tqdm); silent when stderr is not a tty."""

from __future__ import annotations

import sys

from tqdm import tqdm


class TerminalProgress:
    """A ``progress(stage, done, total)`` callable with one bar per stage."""

    def __init__(self, enabled: bool | None = None) -> None:
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self._bars: dict[str, tqdm] = {}

    def __call__(self, stage: str, done: int, total: int) -> None:
        if not self.enabled:
            return
        bar = self._bars.get(stage)
        if bar is None:
            bar = self._bars[stage] = tqdm(total=total, desc=stage, unit="step", leave=False)
        bar.n = min(done, total)
        bar.refresh()

    def close(self) -> None:
        for bar in self._bars.values():
            bar.close()
        self._bars.clear()
