"""Paced sending: recorded gaps kept (scaled by speed), and a stop ends a long gap at once."""

from __future__ import annotations

import math
import threading
import time

import pytest

from drivers.pacing import paced


def _times(stamps: list[float], **kw) -> list[float]:
    t0 = time.monotonic()
    return [time.monotonic() - t0 for _ in paced(stamps, float, **kw)]


def test_items_come_at_their_stamps_scaled_by_speed():
    got = _times([10.0, 10.1, 10.3], speed=2.0)
    assert got[0] < 0.02
    assert got[1] == pytest.approx(0.05, abs=0.02) and got[2] == pytest.approx(0.15, abs=0.02)


def test_infinite_speed_does_not_wait_and_bad_speed_is_an_error():
    assert _times([0.0, 100.0, 200.0], speed=math.inf)[-1] < 0.05
    with pytest.raises(ValueError, match="speed"):
        list(paced([1.0], float, speed=0.0))


def test_stop_ends_a_long_gap_at_once():
    stop = threading.Event()
    threading.Timer(0.1, stop.set).start()
    t0 = time.monotonic()
    got = list(paced([0.0, 30.0], float, stop=stop))
    assert got == [0.0] and time.monotonic() - t0 < 0.5
