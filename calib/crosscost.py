"""The cross-laser term: laser B's matched pose in laser A's frame against the one the
parameters predict.

Per match of B's scan (middle beam at laser-clock time t_b) against A's (t_a): predicted
X_A^-1 * R(t_a)^-1 R(t_b) * X_B, X the lasers' mounts, R the odometry's robot poses at the
two times on the joint clock (each laser's own time offset). Residual: the position
difference (m) and the heading difference (rad), each divided by the term's own noise
(estimated, like the pairs', from the robust spread of its inlier errors).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from calib.cost import whiten
from calib.odometry import Odometry
from contract.params import joint_clock, laser_pose, laser_view
from contract.se2 import compose, inverse, relative, wrap


@dataclass
class CrossCost:
    """The relative-pose residuals of laser ``b`` against laser ``a`` (fixed matches)."""

    odometry: Odometry
    a: str
    b: str
    times_a: np.ndarray  # (C,) laser-clock s of A's scans (middle beam)
    times_b: np.ndarray  # (C,) of B's
    motion: np.ndarray  # (C, 3) B's pose in A's frame, matched
    sigma_position: float = 0.002
    sigma_heading: float = 0.001
    use_heading: bool = True

    def __len__(self) -> int:
        return len(self.motion)

    def predicted(self, params: Mapping[str, float]) -> np.ndarray:
        """B's pose in A's frame (C, 3) under parameters ``params`` (dotted laser names)."""
        pa, pb = laser_view(params, self.a), laser_view(params, self.b)
        times = np.concatenate((joint_clock(self.times_a, pa), joint_clock(self.times_b, pb)))
        robot = self.odometry.poses_at(times, pa)
        n = len(self.times_a)
        between = relative(robot[:n], robot[n:])
        xa, xb = np.array(laser_pose(pa)), np.array(laser_pose(pb))
        return compose(compose(inverse(xa), between), xb)

    def pair_errors(self, params: Mapping[str, float]) -> np.ndarray:
        """Raw errors (C, 3): dx, dy in m (in A's frame), dtheta in rad (predicted minus
        matched)."""
        err = self.predicted(params) - self.motion
        err[:, 2] = wrap(err[:, 2])
        return err

    def residuals(self, params: Mapping[str, float]) -> np.ndarray:
        """Whitened residuals (C, 2 or 3), as the pairs' (heading when they use it)."""
        return whiten(self.pair_errors(params), self.sigma_position, self.sigma_heading,
                      self.use_heading)
