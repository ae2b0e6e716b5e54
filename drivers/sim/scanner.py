"""Simulated 2D scanners: per-beam timing, range noise, quantisation, outliers; a full turn
(NAV350-like, the default) or a narrow field of view with lagging, jittery stamps
(``ScannerModel.urg04lx()``, a Hokuyo URG-04LX as on the mines_rover log)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from drivers.sim.world import raycast_sweep


@dataclass(frozen=True)
class ScannerModel:
    rate_hz: float = 8.0
    beams: int = 1440
    angle_min: float = -np.pi
    range_min: float = 0.05
    range_max: float = 30.0
    range_sigma: float = 0.01
    range_resolution: float = 0.001
    outlier_rate: float = 0.005
    # Angular steps of one mirror turn (0: the beams cover the full turn). With more
    # steps than beams the scan covers beams / steps_per_rev of a turn (a narrower field
    # of view) and takes that share of the scan period.
    steps_per_rev: int = 0
    # Scans come irregularly: each interval is the period +- up to this (s), uniformly,
    # as on the mines_rover log (10 Hz, 60-140 ms apart). Its stamps are the true times
    # (plus the simulation's time offset, the lag): calibrating it with its stamps made
    # periodic gives larger residuals and 2x the time offset's sigma, so its jitter is
    # in when the scans were taken, not in their stamps.
    period_jitter: float = 0.0

    @classmethod
    def urg04lx(cls, **changes) -> ScannerModel:
        """A Hokuyo URG-04LX: 682 beams over 240 deg (1024 steps a turn), 10 Hz, 5.6 m
        range, 1 cm noise, a few outlier beams, scans 60-140 ms apart (give the stamps'
        lag as the simulation's time offset, e.g. the 160 ms of mines_rover)."""
        steps = 1024
        base = cls(
            rate_hz=10.0,
            beams=682,
            steps_per_rev=steps,
            angle_min=-0.5 * (682 - 1) * 2 * np.pi / steps,
            range_min=0.02,
            range_max=5.6,
            range_sigma=0.01,
            range_resolution=0.001,
            outlier_rate=0.005,
            period_jitter=0.04,
        )
        return replace(base, **changes)

    @property
    def angle_increment(self) -> float:
        return 2 * np.pi / (self.steps_per_rev or self.beams)

    @property
    def time_increment(self) -> float:
        return 1.0 / self.rate_hz / (self.steps_per_rev or self.beams)


def scan(
    model: ScannerModel,
    start: float,
    laser_pose_at: Callable[[np.ndarray], np.ndarray],
    segments: np.ndarray,
    rng: np.random.Generator,
) -> np.ndarray:
    """Ranges (float32) of one revolution whose first beam is taken at time ``start``."""
    i = np.arange(model.beams)
    poses = laser_pose_at(start + i * model.time_increment)
    angles = poses[:, 2] + model.angle_min + i * model.angle_increment
    ranges = raycast_sweep(poses[:, :2], angles, segments, model.range_max)
    ranges = ranges + rng.normal(0.0, model.range_sigma, model.beams)
    outlier = rng.random(model.beams) < model.outlier_rate
    ranges[outlier] = rng.uniform(model.range_min, model.range_max * 0.3, int(outlier.sum()))
    if model.range_resolution > 0:
        ranges = np.round(ranges / model.range_resolution) * model.range_resolution
    ranges[(ranges < model.range_min) | (ranges > model.range_max)] = np.inf
    return ranges.astype(np.float32)
