"""``Nav350Source``: the NAV350 client on a background thread, as a ``drivers.source.Source``."""

from __future__ import annotations

import logging
import threading
import time
from collections import deque

from contract.robotfile import RobotFileError, RobotSpec
from drivers.nav350.client import Nav350Client
from drivers.nav350.config import Nav350Config
from drivers.nav350.convert import Nav350Scan, log_messages
from drivers.source import LogMessage

MAX_QUEUED = 2000  # messages kept for a reader that is late; the oldest go first
log = logging.getLogger("drivers.nav350")


class Nav350Source:
    """LaserScan on ``scan_topic`` and, when valid, PoseStamped on ``pose_topic``."""

    name = "nav350"

    def __init__(
        self,
        config: Nav350Config,
        *,
        scan_topic: str = "/scan",
        pose_topic: str | None = "/laser_pose",
        max_queued: int = MAX_QUEUED,
    ) -> None:
        self.config = config
        self.scan_topic = scan_topic
        self.pose_topic = pose_topic
        self.client = Nav350Client(config)
        self._queue: deque[LogMessage] = deque()
        self._max = max_queued
        self._dropped = 0
        self._internal_errors = 0
        self._cond = threading.Condition()
        self._thread: threading.Thread | None = None
        self.last_scan: Nav350Scan | None = None

    def start(self) -> None:
        if self._thread is not None:
            raise RuntimeError("Nav350Source already started")
        self._thread = threading.Thread(target=self._run, name="nav350", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        """The client's scans into the queue; a bug in the driver restarts it, never kills it."""
        while not self.client.stopping:
            try:
                for scan in self.client.scans():
                    self._put(log_messages(scan, self.config, self.scan_topic, self.pose_topic))
                    with self._cond:
                        self.last_scan = scan
            except Exception:  # noqa: BLE001 - a source never dies on bad data
                self._internal_errors += 1
                log.exception("NAV350 driver failed; restarting it in 1 s")
                time.sleep(1.0)

    def _put(self, msgs: list[LogMessage]) -> None:
        with self._cond:
            self._queue.extend(msgs)
            while len(self._queue) > self._max:
                self._queue.popleft()
                self._dropped += 1
            self._cond.notify_all()

    def read(self, timeout: float) -> list[LogMessage]:
        """Messages since the last call; waits up to ``timeout`` s for the first one."""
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

    def stop(self) -> None:
        """Standby, close, join the thread (at most a few seconds)."""
        self.client.stop()
        if self._thread is not None:
            self._thread.join(timeout=5.0)

    def stats(self) -> dict[str, int]:
        out = self.client.stats()
        with self._cond:
            out["queue_dropped"] = self._dropped
            out["queued"] = len(self._queue)
        if self._internal_errors:
            out["internal_errors"] = self._internal_errors
        return out


def source_from_robot(spec: RobotSpec) -> Nav350Source:
    """The NAV350 source of a robot file's validated ``[nav350]`` section and ``[topics]``."""
    if spec.nav350 is None:
        raise RobotFileError("[nav350] section is required to record the NAV350")
    return Nav350Source(
        spec.nav350,
        scan_topic=spec.topics.scan or "/scan",
        pose_topic=spec.topics.laser_pose or "/laser_pose",
    )
