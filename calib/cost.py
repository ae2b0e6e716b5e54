"""Residuals between odometry and laser displacements for one parameter vector.

Per pair (i, j): the robot displacement from wheel odometry, and the laser's displacement
T_L(i, j) conjugated by the extrinsics X: T_R = X * T_L * X^-1. Residual: the position
difference (m) and, weighted, the heading difference (rad), each divided by its noise; with
the matches' information (``PairCost.weigh``), each pair's difference whitened by its own
covariance: its match's, carried into the robot frame, plus the noise the matches leave.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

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


CHI2_1_MEDIAN = 0.4549  # the median of a chi-square with one degree of freedom
# Floors of the pair noise (m, rad): the solver's robust sigmas' and the noise beyond the
# matches' (PairCost.weigh).
MIN_POSITION, MIN_HEADING = 1e-5, 1e-6


def _extra_variance(squared: np.ndarray, stated: np.ndarray, floor: float) -> float:
    """The variance v (at least floor^2) that, added to each error's stated variance, gives
    the errors a chi-square's median: median(squared / (stated + v)) = CHI2_1_MEDIAN (a
    robust, consistent estimate of the noise beyond the stated; bisection in log v)."""
    lo, hi = floor**2, max(float(np.max(squared, initial=0.0)), floor**2) * 1e3
    if squared.size == 0 or np.median(squared / (stated + lo)) <= CHI2_1_MEDIAN:
        return lo
    for _ in range(60):
        mid = np.sqrt(lo * hi)
        if np.median(squared / (stated + mid)) > CHI2_1_MEDIAN:
            lo = mid
        else:
            hi = mid
    return float(np.sqrt(lo * hi))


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
    # Per pair, the scan match's information about the laser motion (P, 3, 3; None: every
    # pair alike, by sigma_position and sigma_heading). Given it, once :meth:`weigh` has
    # run, each pair's error is whitened by its own covariance: the match's, carried into
    # the robot frame, plus the noise the matches do not explain, so a match that leaves a
    # direction loose (a corridor, a few walls in range) counts little along it.
    match_information: np.ndarray | None = None
    _whitening: np.ndarray | None = field(default=None, init=False, repr=False)  # weigh()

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
        err = self.pair_errors(params)
        if self._whitening is not None:
            rows = self._whitening.shape[1]
            return np.einsum("pij,pj->pi", self._whitening, err[:, :rows])
        return whiten(err, self.sigma_position, self.sigma_heading, self.use_heading)

    def weigh(self, params: Mapping[str, float], mask: np.ndarray | None = None) -> None:
        """Fix each pair's whitening (``match_information``) at ``params``: its match's
        covariance carried into the robot frame by the extrinsic, plus the pair noise that
        the matches do not explain, estimated robustly over the pairs of ``mask`` (all:
        None). Nothing without match information."""
        if self.match_information is None:
            return
        rows = 3 if self.use_heading else 2
        cov = self._match_covariance(np.array(laser_pose(params)))
        err = self.pair_errors(params)
        use = np.ones(len(err), dtype=bool) if mask is None else mask
        stated = np.diagonal(cov, axis1=1, axis2=2)[use]
        squared = err[use] ** 2
        position = _extra_variance(squared[:, :2].ravel(), stated[:, :2].ravel(), MIN_POSITION)
        heading = _extra_variance(squared[:, 2], stated[:, 2], MIN_HEADING)
        cov = (cov + np.diag([position, position, heading]))[:, :rows, :rows]
        # W with W^T W = cov^-1: the inverse of cov's Cholesky factor.
        self._whitening = np.linalg.inv(np.linalg.cholesky(cov))

    def _match_covariance(self, extrinsic: np.ndarray) -> np.ndarray:
        """Each match's covariance (P, 3, 3) in the robot frame: the laser motion's, carried
        through conjugate(extrinsic, motion) by its Jacobian (central differences)."""
        assert self.match_information is not None
        step = 1e-6
        cols = []
        for k in range(3):
            d = np.zeros(3)
            d[k] = step
            diff = conjugate(extrinsic, self.laser_motion + d) - conjugate(
                extrinsic, self.laser_motion - d
            )
            diff[:, 2] = wrap(diff[:, 2])
            cols.append(diff / (2 * step))
        g = np.stack(cols, axis=-1)  # (P, 3, 3)
        # The information's eigenvalues floored: a direction the match knows nothing about
        # gets a covariance that swamps the pair noise, not an infinite one.
        lam, vec = np.linalg.eigh(self.match_information)
        lam = np.maximum(lam, 1e-12 * np.maximum(lam[:, -1:], 1.0))
        cov_match = np.einsum("pij,pj,pkj->pik", vec, 1.0 / lam, vec)
        return np.einsum("pij,pjk,plk->pil", g, cov_match, g)

    def position_cost(self, params: Mapping[str, float]) -> float:
        """The reference's cost: sum of squared position errors (m^2)."""
        err = self.pair_errors(params)
        return float(np.sum(err[:, :2] ** 2))
