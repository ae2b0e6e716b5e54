"""``CanJointSource``: a reader thread from a python-can bus to log-contract messages.

The thread opens the bus (retrying with back-off while it cannot), receives frames and
feeds them to a JointStream. A bus that fails (CanError or OSError from ``recv``), or
one that returns nothing while burning CPU (a closed connection), is closed and reopened;
pairing restarts after such a gap, the wheel counter keeps unwrapping.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence

import can
from cantools.database import Database

from contract.robotfile import RobotFile, RobotFileError
from drivers.can.bus import BusOpenError, close_bus, describe, open_bus
from drivers.can.config import CanConfig, load_dbc, with_dbc
from drivers.can.joints import JointStream
from drivers.source import Backoff, ThreadedSource

log = logging.getLogger(__name__)

RECV_TIMEOUT = 0.1  # s: how often the thread looks at its stop flag
BACKOFF = (0.1, 5.0)  # s: first and longest wait between attempts to open the bus
STABLE = 2.0  # s: a bus open this long was working; its loss restarts the back-off
SPIN_LIMIT = 3  # empty receives in a row that burnt CPU: the bus is dead
SPIN_SHARE = 0.1  # CPU s per wall s of an empty receive that counts as burning (a waiting
# receive uses well under 1 %; a spinning one gets its share of a loaded machine's cores)


class CanJointSource(ThreadedSource):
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
        super().__init__(max_queue=max_queue, thread_name="can-reader")
        self.config = config
        self.stream = JointStream(
            config,
            db or load_dbc(config),
            names,
            joints_topic,
            frame_id=str(config.bus.get("channel", "")),
        )
        self._backoff = Backoff(*BACKOFF, stable=STABLE)
        self._connected = False
        self._last_frame = 0.0
        self._last_error = ""
        self._counts = dict.fromkeys(("opens", "open_failures", "bus_lost"), 0)

    def source_stats(self) -> dict[str, int]:
        s = self.stream.stats()
        s.update(self._counts)
        s["connected"] = int(self._connected)
        silent = time.monotonic() - self._last_frame > self.config.max_age
        s["silent"] = int(self._connected and silent)
        return s

    @property
    def last_error(self) -> str:
        return self._last_error

    # ---------------------------------------------------------------- reader thread

    def run_once(self) -> None:
        """Open the bus, receive until it fails, close it; back off before the next try."""
        try:
            bus = open_bus(self.config.bus)
        except BusOpenError as exc:
            self._counts["open_failures"] += 1
            if str(exc) != self._last_error:
                log.error("%s; retrying", exc)
            self._last_error = str(exc)
            self.wait(self._backoff.failed())
            return
        self._counts["opens"] += 1
        self._connected = True
        self._last_frame = time.monotonic()
        log.info("CAN bus open: %s", describe(self.config.bus))
        self._backoff.up()
        try:
            self._pump(bus)
        finally:
            self._connected = False
            close_bus(bus)
        if self.stopping:
            return
        self._counts["bus_lost"] += 1
        self.stream.reset()
        self.wait(self._backoff.failed())

    def _pump(self, bus: can.BusABC) -> None:
        """Receive until stopped or the bus fails; return to have it reopened."""
        spins = 0
        while not self.stopping:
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
            except Exception:  # noqa: BLE001 - the driver never dies on a frame
                self.internal_error(f"CAN frame 0x{msg.arbitration_id:X} not handled")
                continue
            if out:
                self.push(out)


def source_from_robot(spec: RobotFile) -> CanJointSource:
    """The CAN driver a robot file describes: its validated ``[can]`` and every joint of
    its model, in role order (the loader resolved the paths)."""
    if spec.can is None:
        raise RobotFileError("[can] section is required to record over CAN")
    config = with_dbc(spec.can)
    names = tuple(spec.joints[role] for role in config.roles)
    return CanJointSource(config, names, joints_topic=spec.topics.joints)
