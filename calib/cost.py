"""Residuals between odometry and laser displacements for one parameter vector.

Per pair (i, j): the robot displacement from wheel odometry, and the laser's displacement
T_L(i, j) conjugated by the extrinsics X: T_R = X * T_L * X^-1. Residual: the position
difference (m) and, weighted, the heading difference (rad), each divided by its noise.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from calib.odometry import Odometry
from contract.params import joint_clock, laser_pose
from contract.se2 import conjugate, relative, wrap


def whiten(err: np.ndarray, sigma_position: float, sigma_heading: float,
           use_heading: bool) -> np.ndarray:
    """Raw errors (N, 3) as whitened residuals (N, 2), or (N, 3) with the heading."""
    pos = err[:, :2] / sigma_position
    if not use_heading:
        return pos
    return np.column_stack((pos, err[:, 2] / sigma_heading))


@dataclass
class PairCost:
    """The calibration cost over fixed pairs; laser motions are matched once, beforehand.

    ``key_times``: laser-clock times (s) of the key instants; ``pairs`` (P, 2) indices into
    them; ``laser_motion`` (P, 3) the laser's relative pose per pair.
    """

    odometry: Odometry
    key_times: np.ndarray
    pairs: np.ndarray
    laser_motion: np.ndarray
    sigma_position: float = 0.002
    sigma_heading: float = 0.001
    use_heading: bool = True

    def displacements(self, params: Mapping[str, float]) -> tuple[np.ndarray, np.ndarray]:
        """Odometry and laser robot-frame displacements (P, 3) under parameters p."""
        poses = self.odometry.poses_at(joint_clock(self.key_times, params), params)
        odo = relative(poses[self.pairs[:, 0]], poses[self.pairs[:, 1]])
        x = np.array(laser_pose(params))
        return odo, conjugate(x, self.laser_motion)

    def pair_errors(self, params: Mapping[str, float]) -> np.ndarray:
        """Raw errors (P, 3): dx, dy in m, dtheta in rad (odometry minus laser)."""
        odo, las = self.displacements(params)
        err = odo - las
        err[:, 2] = wrap(err[:, 2])
        return err

    def residuals(self, params: Mapping[str, float]) -> np.ndarray:
        """Whitened residuals (P, 2 or 3)."""
        return whiten(self.pair_errors(params), self.sigma_position, self.sigma_heading,
                      self.use_heading)

    def position_cost(self, params: Mapping[str, float]) -> float:
        """The reference's cost: sum of squared position errors (m^2)."""
        err = self.pair_errors(params)
        return float(np.sum(err[:, :2] ** 2))
