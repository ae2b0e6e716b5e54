"""What every sensor driver offers the recorder and the agent: log-contract messages.

A driver is a ``Source``: started once, polled for the messages it produced since the last
call (each a topic, a schema name of ``contract.messages.SCHEMAS``, the message as a dict in the
ROS 2 layout, and its stamp in ns), stopped once. ``stats()`` reports what it counted
(frames, drops, reconnects) for status displays. Sources never raise on bad data.

``ThreadedSource`` is the machinery drivers share: a named daemon thread running the
subclass's ``run_once`` over and over, a bounded queue (the oldest messages go first,
counted), ``read`` on a condition variable, a prompt ``stop``, and ``Backoff`` for
reconnecting. An exception escaping ``run_once`` is counted and logged; the loop goes on.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any, Protocol

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class LogMessage:
    topic: str
    schema: str
    message: dict[str, Any]
    stamp_ns: int


class Source(Protocol):
    name: str

    def start(self) -> None: ...

    def read(self, timeout: float) -> list[LogMessage]:
        """Messages produced since the last call; waits up to ``timeout`` s for the first."""
        ...

    def stop(self) -> None: ...

    def stats(self) -> dict[str, int]: ...


class Backoff:
    """Waits between attempts: ``initial``, doubling up to ``maximum``; back to ``initial``
    once a connection that came up (``up``) stayed up for ``stable`` s before it failed."""

    def __init__(
        self,
        initial: float,
        maximum: float,
        stable: float = 0.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if not 0 < initial <= maximum:
            raise ValueError(f"back-off needs 0 < initial <= maximum, got {initial}, {maximum}")
        self.initial = initial
        self.maximum = maximum
        self.stable = stable
        self._clock = clock
        self._next = initial
        self._up_at: float | None = None

    def up(self) -> None:
        """The connection is up (now)."""
        self._up_at = self._clock()

    def failed(self) -> float:
        """An attempt failed or a connection was lost: the wait before the next attempt."""
        if self._up_at is not None and self._clock() - self._up_at >= self.stable:
            self._next = self.initial
        self._up_at = None
        wait = self._next
        self._next = min(2.0 * wait, self.maximum)
        return wait

    def reset(self) -> None:
        self._next = self.initial
        self._up_at = None


class ThreadedSource:
    """A ``Source`` whose subclass implements ``run_once`` (called in a loop on the thread
    until ``stop``; it must return, or look at ``stopping``, within about a second) and
    ``source_stats``. Messages go out through ``push``."""

    name = "source"
    RESTART = (1.0, 30.0, 10.0)  # s: back-off after run_once raised (initial, max, stable)

    def __init__(self, *, max_queue: int, thread_name: str | None = None) -> None:
        if max_queue < 1:
            raise ValueError(f"max_queue must be at least 1, got {max_queue}")
        self._queue: deque[LogMessage] = deque()
        self._max_queue = max_queue
        self._cond = threading.Condition()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._thread_name = thread_name or self.name
        self._base_counts = {"queue_dropped": 0, "internal_errors": 0}
        self._restart = Backoff(*self.RESTART)

    # ------------------------------------------------------------ for subclasses

    def run_once(self) -> None:
        """One session of the driver (connect, receive until lost or stopped, back off)."""
        raise NotImplementedError

    def source_stats(self) -> dict[str, int]:
        """The subclass's counters; the base adds queued, queue_dropped, internal_errors."""
        return {}

    def on_stop(self) -> None:
        """Called by ``stop`` before joining: make a blocking ``run_once`` return."""

    @property
    def stopping(self) -> bool:
        return self._stop.is_set()

    def wait(self, seconds: float) -> bool:
        """Sleep up to ``seconds``; True (at once) if stopping."""
        return self._stop.wait(seconds)

    def push(self, messages: Iterable[LogMessage]) -> None:
        """Queue messages for ``read``; beyond ``max_queue`` the oldest are dropped, counted."""
        with self._cond:
            self._queue.extend(messages)
            excess = len(self._queue) - self._max_queue
            for _ in range(max(excess, 0)):
                self._queue.popleft()
            self._base_counts["queue_dropped"] += max(excess, 0)
            self._cond.notify_all()

    def internal_error(self, what: str) -> None:
        """Count and log (with traceback) the exception being handled."""
        with self._cond:
            self._base_counts["internal_errors"] += 1
        log.exception("%s: %s", self.name, what)

    # ------------------------------------------------------------ Source protocol

    def start(self) -> None:
        """Start the thread; a second call while it runs does nothing."""
        if self._thread is not None:
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._loop, name=self._thread_name, daemon=True)
        self._thread.start()

    def read(self, timeout: float) -> list[LogMessage]:
        deadline = time.monotonic() + timeout
        with self._cond:
            while not self._queue:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return []
                self._cond.wait(remaining)
            out = list(self._queue)
            self._queue.clear()
            return out

    def stop(self, timeout: float = 5.0) -> None:
        """Stop the thread and join it (at most ``timeout`` s)."""
        self._stop.set()
        self.on_stop()
        if self._thread is not None:
            self._thread.join(timeout=timeout)
            if self._thread.is_alive():
                log.warning("%s: thread did not stop within %.1f s", self.name, timeout)
            self._thread = None

    def stats(self) -> dict[str, int]:
        out = self.source_stats()
        with self._cond:
            out.update(self._base_counts)
            out["queued"] = len(self._queue)
        return out

    # ------------------------------------------------------------ the thread

    def _loop(self) -> None:
        while not self._stop.is_set():
            self._restart.up()
            try:
                self.run_once()
            except Exception:  # noqa: BLE001 - a source never dies on a bug or bad data
                wait = self._restart.failed()
                self.internal_error(f"driver failed; restarting it in {wait:.1f} s")
                self._stop.wait(wait)
