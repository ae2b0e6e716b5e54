"""Items at the pace of their recorded stamps, for the fakes and replays that send them.

python-can's ``MessageSync`` does this for frames, but sleeps in ``time.sleep`` (a stop
request waits out the whole gap, and a recorded log can have long ones), has no speed
factor, and shortens gaps longer than ``skip`` (60 s by default); here every wait is a
``stop.wait``, ``speed`` scales the recorded time, and any item type works.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from typing import TypeVar

T = TypeVar("T")


def paced(
    items: Iterable[T],
    stamp_s: Callable[[T], float],
    *,
    speed: float = 1.0,
    stop: threading.Event | None = None,
    clock: Callable[[], float] = time.monotonic,
) -> Iterator[T]:
    """Yield each item when ``speed`` x real time has reached its stamp (s), the first at
    once; ``speed`` inf: no waiting. Ends early, without yielding, once ``stop`` is set.
    ``clock`` is the time waited on (``stop.wait`` does the waiting)."""
    if not speed > 0:
        raise ValueError(f"speed must be positive, got {speed}")
    stop = stop or threading.Event()
    t0_wall: float | None = None
    t0 = 0.0
    for item in items:
        if t0_wall is None:
            t0_wall, t0 = clock(), stamp_s(item)
        elif not math.isinf(speed):
            delay = t0_wall + (stamp_s(item) - t0) / speed - clock()
            if delay > 0 and stop.wait(delay):
                return
        if stop.is_set():
            return
        yield item
