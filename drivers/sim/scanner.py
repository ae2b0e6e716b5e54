"""A NAV350-like scanner: per-beam timing, range noise, quantisation, outliers."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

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

    @property
    def angle_increment(self) -> float:
        return 2 * np.pi / self.beams

    @property
    def time_increment(self) -> float:
        return 1.0 / self.rate_hz / self.beams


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
