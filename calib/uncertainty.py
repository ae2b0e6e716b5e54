"""Uncertainty and observability at the optimum: Gauss-Newton covariance from the Jacobian."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.solve import Box, Solution

# A parameter the data constrain no better than this fraction of its box is unobservable.
OBSERVABLE_FRACTION = 0.25
EDGE = 0.98


@dataclass(frozen=True)
class Uncertainty:
    std: dict[str, float]
    covariance: np.ndarray  # of the estimated parameters, in SI
    singular_values: np.ndarray  # of the scaled Jacobian, largest first, relative
    unobservable: tuple[str, ...]
    at_edge: tuple[str, ...]

    @property
    def observable(self) -> bool:
        return not self.unobservable


def _pair_scores(solution: Solution) -> np.ndarray:
    """Per-pair gradient contributions g_p = J_p^T r_p (P, n), pairs in time order."""
    residuals = solution.residuals
    rows = residuals.shape[1]
    jac = solution.jacobian.reshape(residuals.shape[0], rows, -1)
    return np.einsum("pkn,pk->pn", jac, residuals)


def _meat(scores: np.ndarray, lags: int) -> np.ndarray:
    """Newey-West estimate of the scores' covariance, with Bartlett weights up to ``lags``."""
    meat = scores.T @ scores
    for lag in range(1, lags + 1):
        w = 1.0 - lag / (lags + 1.0)
        cross = scores[lag:].T @ scores[:-lag]
        meat += w * (cross + cross.T)
    return meat


def assess(solution: Solution, box: Box, lags: int = 2) -> Uncertainty:
    """Covariance of the estimate in SI units, observability and edge-of-box checks.

    The covariance is the sandwich (J^T J)^-1 M (J^T J)^-1, M the Newey-West estimate of
    the per-pair scores' covariance: neighbouring pairs share a scan and a stretch of
    odometry, so their errors correlate, which sigma^2 (J^T J)^-1 would ignore. It is never
    reported smaller than the Gauss-Newton one.
    """
    jac = solution.jacobian
    _, s, vt = np.linalg.svd(jac, full_matrices=False)
    s_max = float(s[0]) if s.size and s[0] > 0 else 1.0
    s_safe = np.maximum(s, 1e-9 * s_max)
    bread = (vt.T / s_safe**2) @ vt
    gauss_newton = bread * solution.sigma2
    n_pairs = solution.residuals.shape[0]
    sandwich = bread @ _meat(_pair_scores(solution), lags) @ bread
    sandwich *= n_pairs / max(n_pairs - len(solution.x), 1)
    scale = np.sqrt(np.maximum(np.diag(sandwich), np.diag(gauss_newton)) / np.diag(gauss_newton))
    cov_x = gauss_newton * np.outer(scale, scale)
    cov = cov_x * np.outer(box.half, box.half)
    std_x = np.sqrt(np.diag(cov_x))
    std = {n: float(v) for n, v in zip(box.names, np.sqrt(np.diag(cov)), strict=True)}
    unobservable = tuple(
        n for n, v in zip(box.names, std_x, strict=True) if v > OBSERVABLE_FRACTION
    )
    at_edge = tuple(n for n, v in zip(box.names, solution.x, strict=True) if abs(v) > EDGE)
    return Uncertainty(std, cov, s / s_max, unobservable, at_edge)
