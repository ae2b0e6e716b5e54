"""Wheel odometry: integrate model increments; robot poses at arbitrary times."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from calib.models import KinematicModel
from contract.se2 import compose


def integrate(dx: np.ndarray, dy: np.ndarray, dth: np.ndarray) -> np.ndarray:
    """Poses (N+1, 3) from body-frame increments, starting at the origin."""
    theta = np.concatenate(([0.0], np.cumsum(dth)))
    c, s = np.cos(theta[:-1]), np.sin(theta[:-1])
    x = np.concatenate(([0.0], np.cumsum(c * dx - s * dy)))
    y = np.concatenate(([0.0], np.cumsum(s * dx + c * dy)))
    return np.stack((x, y, theta), axis=-1)


@dataclass(frozen=True)
class Odometry:
    """Joint samples of one log with a model: poses at any time within the samples.

    ``times`` are seconds on the joint clock; ``positions`` (N, J) the joints there.
    Within a sample interval the joints are interpolated linearly.
    """

    model: KinematicModel
    times: np.ndarray
    positions: np.ndarray
    # The last integration, by the model's parameters: an optimiser's finite differences in
    # the laser's pose or the time offset leave the odometry as it was (half its evaluations).
    _last: list[tuple[tuple[float, ...], np.ndarray]] = field(
        default_factory=list, compare=False, repr=False
    )

    def sample_poses(self, params: Mapping[str, float]) -> np.ndarray:
        """Robot poses (N, 3) at the joint samples, the first at the origin (read-only: the
        last one is kept, and given again while the model's parameters stay the same)."""
        key = tuple(float(params[info.name]) for info in self.model.parameters)
        if self._last and self._last[0][0] == key:
            return self._last[0][1]
        poses = integrate(*self.model.increments(self.positions[:-1], self.positions[1:], params))
        poses.flags.writeable = False
        self._last[:] = [(key, poses)]
        return poses

    def locate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Sample index k and joint positions at times t (clipped into the samples)."""
        t = np.clip(np.asarray(t, dtype=float), self.times[0], self.times[-1])
        k = np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, len(self.times) - 2)
        frac = (t - self.times[k]) / (self.times[k + 1] - self.times[k])
        q = self.positions[k] + frac[:, None] * (self.positions[k + 1] - self.positions[k])
        return k, q

    def poses_at(
        self, t: np.ndarray, params: Mapping[str, float], sample_poses: np.ndarray | None = None
    ) -> np.ndarray:
        """Robot poses (len(t), 3) at times t, in the frame of the first sample."""
        if sample_poses is None:
            sample_poses = self.sample_poses(params)
        k, q = self.locate(t)
        partial = np.stack(self.model.increments(self.positions[k], q, params), axis=-1)
        return compose(sample_poses[k], partial)

    def travel(self, params: Mapping[str, float]) -> tuple[np.ndarray, np.ndarray]:
        """Cumulative |distance| and |rotation| at each sample (for key instants)."""
        dx, dy, dth = self.model.increments(self.positions[:-1], self.positions[1:], params)
        dist = np.concatenate(([0.0], np.cumsum(np.hypot(dx, dy))))
        rot = np.concatenate(([0.0], np.cumsum(np.abs(dth))))
        return dist, rot
