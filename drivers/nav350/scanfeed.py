"""What the fake NAV350 measures: scans replayed from a log, or cast in a simulated world.

A feed gives the k-th revolution since the fake started, in NAV350 units: ranges in mm
(0 = no return) in beam order from ``start_angle_mdeg``, remission, the sensor's pose in
the map (mm, mdeg) when it has one, and the reflectors it sees.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np

from contract.arrays import PoseStream, Scans
from contract.log import read_log
from drivers.nav350.convert import nav_mdeg, ranges_mm
from drivers.sim.scanner import ScannerModel, scan
from drivers.sim.world import make_world, raycast


@dataclass(eq=False)
class FakeScan:
    ranges_mm: np.ndarray  # uint32
    remission: np.ndarray  # uint16, same length
    pose: tuple[int, int, int] | None = None  # x mm, y mm, phi mdeg (map frame)
    reflectors: list[tuple[int, int, int, int]] = field(default_factory=list)  # x, y, dist, phi


class ScanFeed(Protocol):
    start_angle_mdeg: int
    angle_res_mdeg: int

    def scan(self, k: int) -> FakeScan: ...


def synthetic_remission(mm: np.ndarray) -> np.ndarray:
    """A plausible remission when the feed has none: falls with range, 0 for no return."""
    r = mm.astype(np.float64) / 1000.0
    return np.where(mm > 0, np.clip(4000.0 / (1.0 + 0.2 * r), 1, 65535), 0).astype(np.uint16)


class ReplayFeed:
    """Scans of a contract log, in order, looping at the end; poses if the log has them."""

    def __init__(self, scans: Scans, poses: PoseStream | None = None) -> None:
        n = scans.ranges.shape[1]
        res = math.degrees(scans.angle_increment) * 1000.0
        self.angle_res_mdeg = round(res)
        if self.angle_res_mdeg <= 0 or abs(res - self.angle_res_mdeg) * n >= 1.0:
            raise ValueError(
                f"scan layout of {n} beams at {math.degrees(scans.angle_increment):.6f} deg "
                "is not a NAV350 layout (whole mdeg steps)"
            )
        self.start_angle_mdeg = nav_mdeg(scans.angle_min)
        self.count = scans.ranges.shape[0]
        self._mm = ranges_mm(scans.ranges)
        self._stamps = scans.stamps_ns
        self._poses = poses
        self.scans = scans

    @classmethod
    def from_log(
        cls, path: str | Path, topic: str = "/scan", pose_topic: str | None = None
    ) -> ReplayFeed:
        data = read_log(path, joint_names=(), scan_topic=topic, pose_topic=pose_topic)
        if data.scans is None:
            raise ValueError(f"{path}: no scans on {topic}")
        return cls(data.scans, data.poses)

    def scan(self, k: int) -> FakeScan:
        i = k % self.count
        mm = self._mm[i]
        pose = None
        if self._poses is not None and len(self._poses.stamps_ns):
            j = int(np.searchsorted(self._poses.stamps_ns, self._stamps[i]))
            j = min(max(j, 0), len(self._poses.stamps_ns) - 1)
            x, y, yaw = self._poses.poses[j]
            pose = (round(x * 1000.0), round(y * 1000.0), nav_mdeg(yaw))
        return FakeScan(mm, synthetic_remission(mm), pose)


class WorldFeed:
    """The simulator's world: the laser drives a circle in a room with reflectors on walls."""

    def __init__(
        self, rate_hz: float = 8.0, seed: int = 0, radius: float = 2.0, speed: float = 0.4
    ) -> None:
        self.rate_hz = rate_hz
        self.seed = seed
        self.radius = radius
        self.omega = speed / radius
        self.model = ScannerModel(rate_hz=rate_hz)
        self.start_angle_mdeg = nav_mdeg(self.model.angle_min)
        self.angle_res_mdeg = round(math.degrees(self.model.angle_increment) * 1000.0)
        a = np.linspace(0.0, 2 * np.pi, 64)
        path = np.column_stack((radius * np.cos(a), radius * np.sin(a)))
        self.segments = make_world(path, np.random.default_rng(seed))
        walls = self.segments[:4]  # make_world puts the room's four walls first
        self.reflectors = np.array([w[:2] + f * (w[2:] - w[:2]) for w in walls for f in (0.3, 0.7)])

    def laser_pose_at(self, t: np.ndarray) -> np.ndarray:
        a = self.omega * np.asarray(t, dtype=np.float64)
        return np.column_stack((self.radius * np.cos(a), self.radius * np.sin(a), a + np.pi / 2.0))

    def scan(self, k: int) -> FakeScan:
        t = k / self.rate_hz
        rng = np.random.default_rng((self.seed, k))
        ranges = scan(self.model, t, self.laser_pose_at, self.segments, rng)
        mm = ranges_mm(ranges)
        x, y, yaw = self.laser_pose_at(np.array([t]))[0]
        d = self.reflectors - (x, y)
        dist = np.hypot(d[:, 0], d[:, 1])
        bearing = np.arctan2(d[:, 1], d[:, 0]) - yaw
        free = raycast(np.tile((x, y), (len(d), 1)), bearing + yaw, self.segments, 1e9)
        seen = (dist < self.model.range_max) & (free >= dist - 0.05)
        refl = [
            (round(px * 1000), round(py * 1000), round(r * 1000), nav_mdeg(b))
            for (px, py), r, b, ok in zip(self.reflectors, dist, bearing, seen, strict=True)
            if ok
        ]
        remission = synthetic_remission(mm)
        for *_, phi in refl:
            i = round(((phi - self.start_angle_mdeg) % 360000) / self.angle_res_mdeg) % len(mm)
            remission[max(i - 1, 0) : i + 2] = 60000
        return FakeScan(mm, remission, (round(x * 1000), round(y * 1000), nav_mdeg(yaw)), refl)
