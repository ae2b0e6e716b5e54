"""The drivers' shared machinery: back-off, bounded queue, read timeout, errors, stop."""

from __future__ import annotations

import threading
import time

import pytest

from drivers.source import Backoff, LogMessage, ThreadedSource


def msg(i: int) -> LogMessage:
    return LogMessage("/t", "std_msgs/msg/Empty", {}, i)


def test_backoff_doubles_to_its_maximum_and_resets_after_a_stable_connection():
    now = [0.0]
    b = Backoff(0.1, 0.5, stable=2.0, clock=lambda: now[0])
    assert [b.failed() for _ in range(5)] == [0.1, 0.2, 0.4, 0.5, 0.5]
    b.up()
    now[0] += 1.0  # up, but not for long: keeps backing off
    assert b.failed() == 0.5
    b.up()
    now[0] += 2.0  # stayed up long enough: start over
    assert b.failed() == 0.1 and b.failed() == 0.2
    with pytest.raises(ValueError):
        Backoff(1.0, 0.5)


class Scripted(ThreadedSource):
    """Pushes the batches it is given, raises on a batch that is an exception."""

    name = "scripted"
    RESTART = (0.01, 0.01, 10.0)

    def __init__(self, batches: list, max_queue: int = 5) -> None:
        super().__init__(max_queue=max_queue)
        self.batches = list(batches)
        self.done = threading.Event()

    def run_once(self) -> None:
        if not self.batches:
            self.done.set()
            self.wait(0.05)
            return
        batch = self.batches.pop(0)
        if isinstance(batch, Exception):
            raise batch
        self.push(batch)

    def source_stats(self) -> dict[str, int]:
        return {"left": len(self.batches)}


def _run_script(src: Scripted) -> tuple[list, dict]:
    """Run ``src``'s script to its end: what it delivered and its stats."""
    src.start()
    try:
        assert src.done.wait(30.0)
        return src.read(0.1), src.stats()
    finally:
        src.stop()


def test_queue_drops_the_oldest_and_counts_them():
    src = Scripted([[msg(i) for i in range(4)], [msg(i) for i in range(4, 8)]], max_queue=5)
    got, stats = _run_script(src)
    assert [m.stamp_ns for m in got] == [3, 4, 5, 6, 7]
    assert stats == {"left": 0, "queue_dropped": 3, "internal_errors": 0, "queued": 0}


def test_an_exception_is_counted_and_the_thread_goes_on(caplog):
    src = Scripted([RuntimeError("bug"), [msg(1)], ValueError("again"), [msg(2)]])
    got, stats = _run_script(src)
    assert [m.stamp_ns for m in got] == [1, 2]
    assert stats["internal_errors"] == 2
    assert "bug" in caplog.text and "again" in caplog.text


def test_read_waits_its_timeout_and_stop_is_prompt():
    src = Scripted([])
    src.start()
    t0 = time.monotonic()
    assert src.read(0.2) == []
    assert time.monotonic() - t0 > 0.18  # a busy machine only makes it later
    thread = src._thread
    t0 = time.monotonic()
    src.stop()
    assert time.monotonic() - t0 < 5.0
    assert thread is not None and not thread.is_alive() and thread.name == "scripted"
