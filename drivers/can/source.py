"""``CanJointSource``: a reader thread from a python-can bus to log-contract messages.

The thread opens the bus (retrying with back-off while it cannot), receives frames and
feeds them to a JointStream. A bus that fails (CanError or OSError from ``recv``), or
one that returns nothing while burning CPU (a closed connection), is closed and reopened;
pairing restarts after such a gap, the wheel counter keeps unwrapping.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Sequence
from pathlib import Path

import can
from cantools.database import Database

from contract.robotfile import RobotSpec
from drivers.can.bus import BusOpenError, close_bus, describe, open_bus
from drivers.can.config import CanConfig, CanConfigError, load_dbc, with_dbc
from drivers.can.joints import JointStream
from drivers.source import LogMessage

log = logging.getLogger(__name__)

RECV_TIMEOUT = 0.1  # s: how often the thread looks at its stop flag
BACKOFF = (0.1, 5.0)  # s: first and longest wait between attempts to open the bus
STABLE = 2.0  # s: a bus open this long was working; its loss restarts the back-off
SPIN_LIMIT = 3  # empty receives in a row that burnt CPU: the bus is dead
SPIN_SHARE = 0.1  # CPU s per wall s of an empty receive that counts as burning (a waiting
# receive uses well under 1 %; a spinning one gets its share of a loaded machine's cores)


class CanJointSource:
    """The CAN driver as a ``drivers.source.Source`` (names: one per joint, in role order)."""

    name = "can"

    def __init__(
        self,
        config: CanConfig,
        names: Sequence[str],
        *,
        joints_topic: str = "/joint_states",
        db: Database | None = None,
        max_queue: int = 100_000,
    ) -> None:
        self.config = config
        self.stream = JointStream(
            config,
            db or load_dbc(config),
            names,
            joints_topic,
            frame_id=str(config.bus.get("channel", "")),
        )
        self._queue: deque[LogMessage] = deque()
        self._max_queue = max_queue
        self._cond = threading.Condition()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._connected = False
        self._last_frame = 0.0
        self._last_error = ""
        self._counts = dict.fromkeys(
            ("opens", "open_failures", "bus_lost", "queue_dropped", "internal_errors"), 0
        )

    # ---------------------------------------------------------------- Source protocol

    def start(self) -> None:
        if self._thread is not None:
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="can-reader", daemon=True)
        self._thread.start()

    def read(self, timeout: float) -> list[LogMessage]:
        with self._cond:
            if not self._queue:
                self._cond.wait(timeout)
            out = list(self._queue)
            self._queue.clear()
        return out

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None

    def stats(self) -> dict[str, int]:
        s = self.stream.stats()
        s.update(self._counts)
        s["connected"] = int(self._connected)
        silent = time.monotonic() - self._last_frame > self.config.max_age
        s["silent"] = int(self._connected and silent)
        with self._cond:
            s["queued"] = len(self._queue)
        return s

    @property
    def last_error(self) -> str:
        return self._last_error

    # ---------------------------------------------------------------- reader thread

    def _run(self) -> None:
        wait = BACKOFF[0]
        while not self._stop.is_set():
            try:
                bus = open_bus(self.config.bus)
            except BusOpenError as exc:
                self._counts["open_failures"] += 1
                if str(exc) != self._last_error:
                    log.error("%s; retrying", exc)
                self._last_error = str(exc)
                self._stop.wait(wait)
                wait = min(2 * wait, BACKOFF[1])
                continue
            self._counts["opens"] += 1
            self._connected = True
            self._last_frame = time.monotonic()
            log.info("CAN bus open: %s", describe(self.config.bus))
            opened = time.monotonic()
            try:
                self._pump(bus)
            finally:
                self._connected = False
                close_bus(bus)
            if self._stop.is_set():
                break
            self._counts["bus_lost"] += 1
            self.stream.reset()
            if time.monotonic() - opened > STABLE:
                wait = BACKOFF[0]  # it worked for a while: retry soon
            self._stop.wait(wait)
            wait = min(2 * wait, BACKOFF[1])

    def _pump(self, bus: can.BusABC) -> None:
        """Receive until stopped or the bus fails; return to have it reopened."""
        spins = 0
        while not self._stop.is_set():
            wall, cpu = time.monotonic(), time.thread_time()
            try:
                msg = bus.recv(timeout=RECV_TIMEOUT)
            except (can.CanError, OSError, ValueError) as exc:
                self._last_error = f"CAN bus lost ({describe(self.config.bus)}): {exc}"
                log.error("%s", self._last_error)
                return
            if msg is None:
                wall, cpu = time.monotonic() - wall, time.thread_time() - cpu
                spinning = wall > 0.5 * RECV_TIMEOUT and cpu > SPIN_SHARE * wall
                spins = spins + 1 if spinning else 0
                if spins >= SPIN_LIMIT:
                    self._last_error = f"CAN bus dead ({describe(self.config.bus)}): recv spins"
                    log.error("%s", self._last_error)
                    return
                continue
            spins = 0
            self._last_frame = time.monotonic()
            try:
                out = self.stream.feed(msg)
            except Exception as exc:  # noqa: BLE001 - the driver never dies on a frame
                self._counts["internal_errors"] += 1
                log.exception("CAN frame 0x%X not handled: %s", msg.arbitration_id, exc)
                continue
            if out:
                self._push(out)

    def _push(self, out: list[LogMessage]) -> None:
        with self._cond:
            self._queue.extend(out)
            excess = len(self._queue) - self._max_queue
            for _ in range(max(excess, 0)):
                self._queue.popleft()
                self._counts["queue_dropped"] += 1
            self._cond.notify_all()


def source_from_robot(spec: RobotSpec, base_dir: str | Path | None = None) -> CanJointSource:
    """The CAN driver a robot file describes: its validated ``[can]`` and every joint of
    its model, in role order. ``base_dir`` is ignored: the loader resolved the paths."""
    del base_dir
    if spec.can is None:
        raise CanConfigError("[can] section is required to record over CAN")
    config = with_dbc(spec.can)
    names = tuple(spec.joints[role] for role in config.roles)
    return CanJointSource(config, names, joints_topic=spec.topics.joints)
