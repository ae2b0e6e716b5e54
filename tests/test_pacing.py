"""Paced sending: recorded gaps kept (scaled by speed), and a stop ends a long gap at once.

The clock is injected: a fake one that a wait advances, so the waits asked for are exact
and no assertion depends on how busy the machine is.
"""

from __future__ import annotations

import math
import threading
import time

import pytest

from drivers.pacing import paced


class FakeTime:
    """A clock and a stop event in one: ``wait`` records the delay and advances the clock
    (by ``lag`` more, as a busy machine oversleeps); ``stop_after`` waits then stop."""

    def __init__(self, lag: float = 0.0, stop_after: int | None = None) -> None:
        self.now = 100.0
        self.waits: list[float] = []
        self.lag = lag
        self.stop_after = stop_after

    def __call__(self) -> float:
        return self.now

    def wait(self, delay: float) -> bool:
        self.waits.append(delay)
        self.now += delay + self.lag
        return self.stop_after is not None and len(self.waits) >= self.stop_after

    def is_set(self) -> bool:
        return self.stop_after is not None and len(self.waits) >= self.stop_after


def _paced(stamps: list[float], fake: FakeTime, **kw) -> list[tuple[float, float]]:
    """(item, fake time it was yielded) of each item."""
    return [(s, fake.now) for s in paced(stamps, float, stop=fake, clock=fake, **kw)]


def test_items_come_at_their_stamps_scaled_by_speed():
    fake = FakeTime()
    got = _paced([10.0, 10.1, 10.3], fake, speed=2.0)
    assert [s for s, _ in got] == [10.0, 10.1, 10.3]
    assert fake.waits == pytest.approx([0.05, 0.1])
    assert [t - 100.0 for _, t in got] == pytest.approx([0.0, 0.05, 0.15])


def test_a_late_wakeup_does_not_delay_the_items_after_it():
    fake = FakeTime(lag=0.03)  # every wait oversleeps by 30 ms
    got = _paced([0.0, 0.1, 0.2, 0.3], fake)
    assert fake.waits == pytest.approx([0.1, 0.07, 0.07])  # the schedule, not the gaps
    assert got[-1][1] - 100.0 == pytest.approx(0.33)


def test_infinite_speed_does_not_wait_and_bad_speed_is_an_error():
    fake = FakeTime()
    assert [s for s, _ in _paced([0.0, 100.0, 200.0], fake, speed=math.inf)] == [0, 100, 200]
    assert fake.waits == []
    with pytest.raises(ValueError, match="speed"):
        list(paced([1.0], float, speed=0.0))


def test_a_stop_during_a_wait_ends_without_the_next_item():
    fake = FakeTime(stop_after=1)
    assert [s for s, _ in _paced([0.0, 30.0, 60.0], fake)] == [0.0]
    assert fake.waits == [30.0]


def test_a_real_stop_ends_a_long_gap_at_once():
    stop = threading.Event()
    threading.Timer(0.1, stop.set).start()
    t0 = time.monotonic()
    got = list(paced([0.0, 3600.0], float, stop=stop))
    assert got == [0.0] and time.monotonic() - t0 < 60.0  # not the hour's gap
