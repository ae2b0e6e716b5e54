"""Which finished log segments to delete to stay within a disk budget, and the pins that forbid it.

A pin is a time window that a pending or running calibration needs: no segment whose data
overlaps a pinned window is deleted. Deletion goes oldest first.
"""

from __future__ import annotations

import itertools
import threading
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path


@dataclass
class Segment:
    """A finished segment file: its data time range (log times, ns; None when it has none)."""

    path: Path
    opened_ns: int
    seq: int
    size: int
    start_ns: int | None
    end_ns: int | None

    def overlaps(self, start_ns: int, end_ns: int) -> bool:
        if self.start_ns is None or self.end_ns is None:
            return False
        return self.start_ns <= end_ns and self.end_ns >= start_ns


class Pins:
    """Pinned time windows (ns), each under a token; safe to use from any thread."""

    def __init__(self) -> None:
        self._windows: dict[int, tuple[int, int]] = {}
        self._tokens = itertools.count(1)
        self._lock = threading.Lock()

    def pin(self, start_ns: int, end_ns: int) -> int:
        if end_ns < start_ns:
            raise ValueError(f"pin window ends before it starts ({start_ns} > {end_ns})")
        with self._lock:
            token = next(self._tokens)
            self._windows[token] = (int(start_ns), int(end_ns))
            return token

    def unpin(self, token: int) -> bool:
        """Remove a pin; False when the token is unknown (already unpinned)."""
        with self._lock:
            return self._windows.pop(token, None) is not None

    def windows(self) -> list[tuple[int, int]]:
        with self._lock:
            return list(self._windows.values())

    def holds(self, segment: Segment) -> bool:
        return any(segment.overlaps(a, b) for a, b in self.windows())


def to_delete(
    segments: Iterable[Segment], budget_bytes: int, other_bytes: int, pins: Pins
) -> list[Segment]:
    """The segments to delete, oldest first, so that their total plus ``other_bytes`` (the
    active file) fits ``budget_bytes``; pinned ones are skipped, so the result may not fit."""
    ordered = sorted(segments, key=lambda s: (s.opened_ns, s.seq))
    total = other_bytes + sum(s.size for s in ordered)
    chosen: list[Segment] = []
    for segment in ordered:
        if total <= budget_bytes:
            break
        if pins.holds(segment):
            continue
        chosen.append(segment)
        total -= segment.size
    return chosen
