"""Drivers' health as the agent sees it: message rates, silence, faults and since when."""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

RATE_WINDOW_S = 5.0


@dataclass
class DriverHealth:
    """What one source delivered: counts, a rate over the last seconds, its fault if any."""

    name: str
    silent_after_s: float = 2.0
    clock: Callable[[], float] = time.monotonic
    messages: int = 0
    last_s: float | None = None
    fault: str | None = None
    fault_since: float | None = None
    _recent: deque[float] = field(default_factory=deque)

    def delivered(self, count: int) -> None:
        if count <= 0:
            return
        now = self.clock()
        self.messages += count
        self.last_s = now
        self._recent.extend([now] * count)
        self._trim(now)

    def _trim(self, now: float) -> None:
        while self._recent and now - self._recent[0] > RATE_WINDOW_S:
            self._recent.popleft()

    @property
    def rate_hz(self) -> float:
        now = self.clock()
        self._trim(now)
        return len(self._recent) / RATE_WINDOW_S

    def check(self, started_s: float, alive: bool) -> str | None:
        """Update and return the fault: a dead thread, or silence past ``silent_after_s``."""
        now = self.clock()
        fault: str | None
        if not alive:
            fault = "driver thread stopped"
        elif self.last_s is None:
            fault = "no data yet" if now - started_s > self.silent_after_s else None
        elif now - self.last_s > self.silent_after_s:
            fault = f"silent for {now - self.last_s:.0f} s"
        else:
            fault = None
        if fault is None:
            self.fault, self.fault_since = None, None
        elif self.fault is None or self.fault_since is None:
            self.fault, self.fault_since = fault, now
        else:
            self.fault = fault
        return self.fault

    def to_json(self, stats: dict[str, Any]) -> dict[str, Any]:
        now = self.clock()
        return {
            "rate_hz": round(self.rate_hz, 2),
            "messages": self.messages,
            "last_s_ago": None if self.last_s is None else round(now - self.last_s, 3),
            "fault": self.fault,
            "fault_for_s": None if self.fault_since is None else round(now - self.fault_since, 1),
            "stats": stats,
        }


def source_alive(source: Any) -> bool:
    """Whether a source's thread runs (sources without a visible thread count as alive)."""
    alive = getattr(source, "alive", None)
    if isinstance(alive, bool):
        return alive
    if callable(alive):
        return bool(alive())
    thread = getattr(source, "_thread", None)
    return thread is None or thread.is_alive()
