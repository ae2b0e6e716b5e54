"""A laser knocked part-way through a drive: its yaw and x change at one instant.

``Knock(at_s, laser_yaw, laser_x)`` adds the given changes (rad, m) to the true laser pose
from ``at_s`` s into the drive on; before it the drive's truth holds. The simulator renders
every beam with the pose in force at the beam's time, and its truth file records both
poses and the instant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from contract.params import laser_pose


@dataclass(frozen=True)
class Knock:
    """At ``at_s`` s into the drive the laser turns by ``laser_yaw`` rad and moves by
    ``laser_x`` m along the robot's x axis."""

    at_s: float
    laser_yaw: float = math.radians(1.5)
    laser_x: float = 0.005

    def __post_init__(self) -> None:
        if not (math.isfinite(self.at_s) and self.at_s >= 0.0):
            raise ValueError(f"a knock's at_s must be a time >= 0 s, got {self.at_s!r}")

    def after(self, true: dict[str, float]) -> dict[str, float]:
        """The true parameters after the knock."""
        return {
            **true,
            "laser_yaw": true["laser_yaw"] + self.laser_yaw,
            "laser_x": true["laser_x"] + self.laser_x,
        }

    def extrinsic_at(self, t: np.ndarray, true: dict[str, float]) -> np.ndarray:
        """The laser pose on the robot (..., 3) at drive times ``t`` (s)."""
        before = np.array(laser_pose(true))
        after = np.array(laser_pose(self.after(true)))
        knocked = np.asarray(t, dtype=float)[..., None] >= self.at_s
        return np.where(knocked, after, before)
