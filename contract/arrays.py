"""The typed arrays the engine reads from a log: joints, scans, laser poses."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np


@dataclass(frozen=True)
class JointSamples:
    """Joint positions over time: ``positions[k, j]`` is joint ``names[j]`` at ``stamps_ns[k]``."""

    stamps_ns: np.ndarray
    names: tuple[str, ...]
    positions: np.ndarray

    def between(self, start_ns: int, end_ns: int) -> JointSamples:
        keep = (self.stamps_ns >= start_ns) & (self.stamps_ns <= end_ns)
        return replace(self, stamps_ns=self.stamps_ns[keep], positions=self.positions[keep])


@dataclass(frozen=True)
class Scans:
    """Laser scans of one fixed beam layout; ``ranges`` (M, B) in m, no return = inf."""

    stamps_ns: np.ndarray
    angle_min: float
    angle_increment: float
    time_increment: float
    range_min: float
    range_max: float
    ranges: np.ndarray
    frame_id: str = "laser"

    @property
    def angles(self) -> np.ndarray:
        return self.angle_min + self.angle_increment * np.arange(self.ranges.shape[1])

    def between(self, start_ns: int, end_ns: int) -> Scans:
        keep = (self.stamps_ns >= start_ns) & (self.stamps_ns <= end_ns)
        return replace(self, stamps_ns=self.stamps_ns[keep], ranges=self.ranges[keep])


@dataclass(frozen=True)
class PoseStream:
    """The laser's own pose in a fixed frame: x, y (m), yaw (rad) at ``stamps_ns``."""

    stamps_ns: np.ndarray
    poses: np.ndarray  # (N, 3)

    def between(self, start_ns: int, end_ns: int) -> PoseStream:
        keep = (self.stamps_ns >= start_ns) & (self.stamps_ns <= end_ns)
        return replace(self, stamps_ns=self.stamps_ns[keep], poses=self.poses[keep])


@dataclass
class LogData:
    """What a calibration needs from a log, plus what was dropped while reading it."""

    joints: JointSamples
    scans: Scans | None = None
    poses: PoseStream | None = None
    warnings: list[str] = field(default_factory=list)
    lasers: dict[str, Scans] = field(default_factory=dict)  # [lasers]: each laser's scans

    def laser(self, name: str) -> LogData:
        """The log as one laser sees it: the joints and that laser's scans."""
        return LogData(self.joints, scans=self.lasers[name], warnings=self.warnings)

    def between(self, start_ns: int, end_ns: int) -> LogData:
        """The data stamped within [start_ns, end_ns] (a calibration window)."""
        return LogData(
            self.joints.between(start_ns, end_ns),
            scans=self.scans.between(start_ns, end_ns) if self.scans is not None else None,
            poses=self.poses.between(start_ns, end_ns) if self.poses is not None else None,
            warnings=list(self.warnings),
            lasers={n: s.between(start_ns, end_ns) for n, s in self.lasers.items()},
        )
