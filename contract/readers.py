"""One small reader per message type: decoded ROS 2 messages -> the engine's typed arrays.

Each reader takes messages of its topic with ``add``, and ``finish`` builds its arrays,
dropping and counting what cannot be used (NaN, stamps going backwards, other layouts).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from contract.arrays import JointSamples, PoseStream, Scans
from contract.mcap_reader import LogError
from contract.messages import stamp_ns, yaw_of


def monotonic_mask(stamps: np.ndarray) -> np.ndarray:
    """True for samples whose stamp is later than every earlier kept one."""
    if stamps.size == 0:
        return np.zeros(0, dtype=bool)
    running = np.maximum.accumulate(stamps)
    keep = np.ones(stamps.size, dtype=bool)
    keep[1:] = stamps[1:] > running[:-1]
    return keep


def drop_backwards(what: str, stamps: np.ndarray, warnings: list[str]) -> np.ndarray:
    """The mask of :func:`monotonic_mask`, with a warning counting what it drops."""
    keep = monotonic_mask(stamps)
    dropped = int(np.count_nonzero(~keep))
    if dropped:
        warnings.append(f"{what}: dropped {dropped} samples whose stamp went backwards")
    return keep


class _Reader:
    """Stamps and rows of one topic."""

    SCHEMA = ""  # the message type it reads

    def __init__(self, topic: str) -> None:
        self.topic = topic
        self.seen = 0
        self.stamps: list[int] = []
        self.rows: list[Any] = []


class JointReader(_Reader):
    """``sensor_msgs/msg/JointState``: the named joints' positions in the given order."""

    SCHEMA = "sensor_msgs/msg/JointState"

    def __init__(self, topic: str, joint_names: tuple[str, ...]) -> None:
        super().__init__(topic)
        self.joint_names = tuple(joint_names)
        self.names_seen: set[str] = set()
        self._names: list[str] | None = None  # the last message's names and their indices
        self._idx: list[int] = []

    def add(self, msg: Any) -> None:
        self.seen += 1
        names = list(msg.name)
        if names != self._names:
            self.names_seen.update(names)
            self._names = names
            self._idx = [names.index(n) if n in names else -1 for n in self.joint_names]
        position = msg.position
        if any(i < 0 or i >= len(position) for i in self._idx):
            return  # a joint missing, or no position for it
        row = [float(position[i]) for i in self._idx]
        self.rows.append(row)
        self.stamps.append(stamp_ns(msg.header))

    def finish(self, warnings: list[str], source: str) -> JointSamples:
        if not self.stamps:
            missing = [n for n in self.joint_names if n not in self.names_seen]
            raise LogError(
                f"{source}: joint(s) {missing} not found in {self.topic}; "
                f"names in the log: {sorted(self.names_seen)}"
            )
        if len(self.stamps) < self.seen:
            warnings.append(
                f"{self.topic}: {self.seen - len(self.stamps)} messages lack the joints "
                f"{list(self.joint_names)} and were skipped"
            )
        stamps = np.asarray(self.stamps, dtype=np.int64)
        rows = np.asarray(self.rows, dtype=np.float64).reshape(len(stamps), -1)
        finite = np.all(np.isfinite(rows), axis=1)
        if not finite.all():
            warnings.append(f"{self.topic}: dropped {int((~finite).sum())} samples with NaN/inf")
            stamps, rows = stamps[finite], rows[finite]
        keep = drop_backwards(self.topic, stamps, warnings)
        return JointSamples(stamps[keep], self.joint_names, rows[keep])


class ScanReader(_Reader):
    """``sensor_msgs/msg/LaserScan`` of one beam layout (the first scan's); no return = inf.

    Ranges go straight into float32 blocks of BLOCK scans, copied once into the final
    array (a 20-minute log's 9,600 scans hold 55 MB; per-message rows stacked at the end
    needed three times that).
    """

    SCHEMA = "sensor_msgs/msg/LaserScan"

    BLOCK = 256

    def __init__(self, topic: str) -> None:
        super().__init__(topic)
        self.layout: tuple[float, float, float, int] | None = None
        self.first: Any = None
        self.mismatched = 0
        self._blocks: list[np.ndarray] = []

    def add(self, msg: Any) -> None:
        self.seen += 1
        # Rounded: a key to compare later scans' layouts by.
        layout = (
            round(float(msg.angle_min), 7),
            round(float(msg.angle_increment), 9),
            float(msg.time_increment),
            len(msg.ranges),
        )
        if self.layout is None:
            self.layout, self.first = layout, msg
        elif layout != self.layout:
            self.mismatched += 1
            return
        row = len(self.stamps) % self.BLOCK
        if row == 0:
            self._blocks.append(np.empty((self.BLOCK, layout[3]), dtype=np.float32))
        self._blocks[-1][row] = msg.ranges
        self.stamps.append(stamp_ns(msg.header))

    def finish(self, warnings: list[str]) -> Scans | None:
        if self.first is None or self.layout is None:
            return None
        if self.mismatched:
            warnings.append(f"{self.topic}: skipped {self.mismatched} scans with another layout")
        first = self.first
        stamps = np.asarray(self.stamps, dtype=np.int64)
        keep = drop_backwards(self.topic, stamps, warnings)
        ranges = np.empty((int(keep.sum()), self.layout[3]), dtype=np.float32)
        done = 0
        for k, block in enumerate(self._blocks):
            rows = slice(k * self.BLOCK, min((k + 1) * self.BLOCK, len(stamps)))
            part = block[: rows.stop - rows.start][keep[rows]]
            ranges[done : done + len(part)] = part
            done += len(part)
            self._blocks[k] = ranges[:0]  # freed as it is copied
        self._blocks = []
        lo, hi = float(first.range_min), float(first.range_max)
        bad = ~np.isfinite(ranges) | (ranges < lo) | (ranges > hi)
        ranges[bad] = np.inf
        return Scans(
            stamps_ns=stamps[keep],
            angle_min=float(first.angle_min),
            angle_increment=float(first.angle_increment),
            time_increment=float(first.time_increment),
            range_min=lo,
            range_max=hi if math.isfinite(hi) else math.inf,
            ranges=ranges,
            frame_id=first.header.frame_id or "laser",
        )


class PoseReader(_Reader):
    """``geometry_msgs/msg/PoseStamped``: planar x, y, yaw of the laser in a fixed frame."""

    SCHEMA = "geometry_msgs/msg/PoseStamped"

    def add(self, msg: Any) -> None:
        self.seen += 1
        p = msg.pose
        self.stamps.append(stamp_ns(msg.header))
        self.rows.append((float(p.position.x), float(p.position.y), yaw_of(p.orientation)))

    def finish(self, warnings: list[str]) -> PoseStream:
        stamps = np.asarray(self.stamps, dtype=np.int64)
        poses = np.asarray(self.rows, dtype=np.float64).reshape(-1, 3)
        finite = np.all(np.isfinite(poses), axis=1)
        if not finite.all():
            warnings.append(f"{self.topic}: dropped {int((~finite).sum())} poses with NaN/inf")
            stamps, poses = stamps[finite], poses[finite]
        keep = drop_backwards(self.topic, stamps, warnings)
        return PoseStream(stamps[keep], poses[keep])
