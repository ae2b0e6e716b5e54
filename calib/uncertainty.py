"""Uncertainty and observability at the optimum: a sandwich covariance from the Jacobian.

Why not sigma^2 (J^T J)^-1 (docs/benchmarks.md, "Coverage of the reported sigma"): the
pairs' errors are not independent and alike. Consecutive pairs share a key scan, so their
errors correlate (at lag 1 about -0.2 on a 240-degree scanner, -0.3 on a 360-degree one,
little beyond); and a few pairs carry most of what the data say about some parameters (the
time offset: the pairs where the robot speeds up or turns), their residuals shrunk by the
fit towards them. The covariance is therefore the sandwich (J^T J)^-1 M (J^T J)^-1 with

- per pair, the score J_p^T (I - H_pp)^-1 r_p: the residual a pair would have were it left
  out of the fit (HC3, the jackknife's leverage correction; H_pp the pair's block of the hat
  matrix J (J^T J)^-1 J^T);
- M the Newey-West (Bartlett) estimate of those scores' long-run covariance, its bandwidth
  chosen from the data by Andrews' (1991) AR(1) plug-in rule.

Bartlett's kernel counts lag 1 only in part (about 0.7 at the bandwidths chosen), where the
errors' lag-1 correlation is all there is on a 360-degree scanner: each parameter's
variance is therefore the MA(1) one (lag 1 in full, nothing beyond), guarded from its noisy
lag-1 estimate by LAG1_GUARD times the Bartlett one (FEW_PAIRS_GUARD for a parameter on few
pairs; docs/benchmarks.md, "Tenth round" and "Fifteenth round").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.solve import Box, Solution

# A parameter the data constrain no better than this fraction of its box is unobservable.
OBSERVABLE_FRACTION = 0.25
EDGE = 0.98
# (I - H_pp)'s eigenvalues are floored here: a pair that alone fixes a direction (leverage
# 1) would divide by zero; it then counts at most 1 / MIN_SLACK times its residual.
MIN_SLACK = 0.01
MAX_RHO = 0.97  # the AR(1) coefficients of Andrews' rule are clipped to +-MAX_RHO
# A parameter whose information rests on fewer effective pairs than this: its sandwich
# variance is the square of a handful of residuals (on a 240-degree scanner the time
# offset's can sit 86 % on the first pair, where the robot starts), too noisy to trust;
# it is reported no smaller than :func:`lag1_gauss_newton`'s, whose noise is pooled over
# all pairs (docs/benchmarks.md, "Twelfth round").
MIN_EFFECTIVE_PAIRS = 10.0
# Each parameter's variance is its MA(1) sandwich's, but no less than this fraction of the
# Bartlett sandwich's: the lag-1 estimate from some 70 pairs can come out far too negative.
# 0.7: the MA(1) ratio a lag-1 correlation of -0.3 gives at Bartlett's weight of about 0.7
# (docs/benchmarks.md, "Fifteenth round"). A parameter on fewer than MIN_EFFECTIVE_PAIRS
# effective pairs, whose lag-1 estimate rests on a handful of residuals, keeps 0.9.
LAG1_GUARD = 0.7
FEW_PAIRS_GUARD = 0.9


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


def pair_scores(solution: Solution) -> np.ndarray:
    """Per-pair gradient contributions g_p = J_p^T r_p (P, n), pairs in time order."""
    residuals = solution.residuals
    rows = residuals.shape[1]
    jac = solution.jacobian.reshape(residuals.shape[0], rows, -1)
    return np.einsum("pkn,pk->pn", jac, residuals)


def left_out_scores(solution: Solution, b: np.ndarray) -> np.ndarray:
    """Per-pair scores J_p^T (I - H_pp)^-1 r_p (P, n): each pair's residual as if it had been
    left out of the fit (HC3); ``b`` is (J^T J)^-1."""
    residuals = solution.residuals
    n_pairs, rows = residuals.shape
    jac = solution.jacobian.reshape(n_pairs, rows, -1)
    hat = np.einsum("pkn,nm,plm->pkl", jac, b, jac)  # (P, rows, rows), symmetric
    w, v = np.linalg.eigh(np.eye(rows) - hat)
    inv = np.einsum("pkm,pm,plm->pkl", v, 1.0 / np.maximum(w, MIN_SLACK), v)
    adjusted = np.einsum("pkl,pl->pk", inv, residuals)
    return np.einsum("pkn,pk->pn", jac, adjusted)


def andrews_bandwidth(scores: np.ndarray) -> float:
    """Andrews' (1991) automatic bandwidth of the Bartlett kernel: each score component
    fitted as AR(1), equally weighted after scaling to unit innovation variance."""
    n = len(scores)
    if n < 3:
        return 0.0
    x = scores - scores.mean(axis=0)
    num = den = 0.0
    for col in x.T:
        lagged = float(col[:-1] @ col[:-1])
        if lagged <= 0.0:
            continue
        rho = float(np.clip((col[1:] @ col[:-1]) / lagged, -MAX_RHO, MAX_RHO))
        num += 4.0 * rho**2 / ((1.0 - rho) ** 6 * (1.0 + rho) ** 2)
        den += 1.0 / (1.0 - rho) ** 4
    if den <= 0.0:
        return 0.0
    return min(1.1447 * (num / den * n) ** (1.0 / 3.0), n - 1.0)


def newey_west(scores: np.ndarray, bandwidth: float) -> np.ndarray:
    """Newey-West estimate of the scores' long-run covariance: Bartlett weights
    1 - lag / bandwidth for the lags below the bandwidth (positive semi-definite)."""
    meat = scores.T @ scores
    lag = 1
    while lag < bandwidth and lag < len(scores):
        w = 1.0 - lag / bandwidth
        cross = scores[lag:].T @ scores[:-lag]
        meat += w * (cross + cross.T)
        lag += 1
    return meat


def ma1(scores: np.ndarray) -> np.ndarray:
    """The scores' long-run covariance with lag 1 counted in full and nothing beyond (not
    positive semi-definite in general: :func:`assess` uses its diagonal only)."""
    cross = scores[1:].T @ scores[:-1]
    return scores.T @ scores + cross + cross.T


def bread(solution: Solution) -> np.ndarray:
    """(J^T J)^-1 by the SVD of J (tiny singular values floored), in scaled coordinates."""
    _, s, vt = np.linalg.svd(solution.jacobian, full_matrices=False)
    return _bread_of(s, vt)


def _bread_of(s: np.ndarray, vt: np.ndarray) -> np.ndarray:
    """(J^T J)^-1 from J's singular values ``s`` (largest first) and right vectors ``vt``."""
    s_max = float(s[0]) if s.size and s[0] > 0 else 1.0
    s_safe = np.maximum(s, 1e-9 * s_max)
    return (vt.T / s_safe**2) @ vt


def gauss_newton(solution: Solution) -> np.ndarray:
    """sigma^2 (J^T J)^-1: the covariance were the pairs' errors independent and alike."""
    return bread(solution) * solution.sigma2


def sandwich(
    solution: Solution, lags: float | None = None, b: np.ndarray | None = None
) -> np.ndarray:
    """(J^T J)^-1 M (J^T J)^-1 with Bartlett's M (module docstring), times n/(n-k) for the k
    parameters fitted to n pairs; ``lags``: Newey-West's lags (bandwidth lags + 1), None to
    choose the bandwidth from the data; ``b``: :func:`bread`, if the caller has it."""
    b = bread(solution) if b is None else b
    return _bartlett(left_out_scores(solution, b), b, lags)


def _bartlett(scores: np.ndarray, b: np.ndarray, lags: float | None) -> np.ndarray:
    bandwidth = andrews_bandwidth(scores) if lags is None else lags + 1.0
    return _sandwich_of(b, newey_west(scores, bandwidth), len(scores))


def _sandwich_of(b: np.ndarray, meat: np.ndarray, n_pairs: int) -> np.ndarray:
    """b M b, times n/(n-k) for the k parameters fitted to n pairs."""
    return b @ meat @ b * (n_pairs / max(n_pairs - len(b), 1))


def lag1_guarded(
    scores: np.ndarray, b: np.ndarray, cov_x: np.ndarray,
    guard: float | np.ndarray | None = LAG1_GUARD,
) -> np.ndarray:
    """``cov_x`` (the Bartlett sandwich of ``scores``) rescaled per parameter to the MA(1)
    variance, floored at ``guard`` times its own (module docstring; None: ``cov_x`` as it
    is); the correlations kept, so the covariance stays positive semi-definite."""
    if guard is None:
        return cov_x
    lagged = np.diag(_sandwich_of(b, ma1(scores), len(scores)))
    return with_variances(cov_x, np.maximum(lagged, guard * np.diag(cov_x)))


def with_variances(cov: np.ndarray, variances: np.ndarray) -> np.ndarray:
    """``cov`` rescaled per parameter to ``variances``, its correlations kept."""
    own = np.maximum(np.diag(cov), 1e-300)
    scale = np.sqrt(np.maximum(variances, 0.0) / own)
    return cov * np.outer(scale, scale)


def lag1_gauss_newton(solution: Solution, b: np.ndarray) -> np.ndarray:
    """Per parameter, the Gauss-Newton variance with the residuals' lag 1 modelled: the
    residuals' covariance S0 and lag-1 cross-covariance S1 (rows x rows), each pooled over
    every pair, propagated through the Jacobian, b (sum J_p' S0 J_p + sum (J_p+1' S1 J_p +
    its transpose)) b; scaled by n/(n-k) as sigma^2 is. Where a parameter rests on a
    handful of pairs, its sandwich is the square of their residuals: this one pools the
    noise over all pairs, as Gauss-Newton's does, without assuming the pairs independent."""
    residuals = solution.residuals
    n_pairs, rows = residuals.shape
    jac = solution.jacobian.reshape(n_pairs, rows, -1)
    scale = residuals.size / max(residuals.size - len(b), 1) / max(n_pairs, 1)
    s0 = residuals.T @ residuals * scale
    s1 = residuals[1:].T @ residuals[:-1] * scale
    meat = np.einsum("pkn,kl,plm->nm", jac, s0, jac)
    cross = np.einsum("pkn,kl,plm->nm", jac[1:], s1, jac[:-1])
    return np.diag(b @ (meat + cross + cross.T) @ b)


def effective_pairs(solution: Solution, b: np.ndarray) -> np.ndarray:
    """Per parameter, the number of pairs its Gauss-Newton variance effectively rests on:
    (sum c_p)^2 / sum c_p^2, c_p the pair's share (B J_p^T J_p B)_kk."""
    rows = solution.residuals.shape[1]
    jac = solution.jacobian.reshape(solution.residuals.shape[0], rows, -1)
    c = np.sum((jac @ b) ** 2, axis=1)  # (P, n)
    total = np.sum(c**2, axis=0)
    return np.where(total > 0, np.sum(c, axis=0) ** 2 / np.where(total > 0, total, 1.0), 0.0)


def assess(
    solution: Solution, box: Box, lags: float | None = None,
    lag1_guard: float | None = LAG1_GUARD,
) -> Uncertainty:
    """Covariance of the estimate in SI units (the sandwich, its lag 1 counted in full and
    guarded by ``lag1_guard``: module docstring; with ``lags`` given or ``lag1_guard``
    None, the Bartlett sandwich),
    observability and edge-of-box checks. A parameter resting on fewer than
    MIN_EFFECTIVE_PAIRS pairs is guarded at no less than FEW_PAIRS_GUARD, and reported no
    smaller than its :func:`lag1_gauss_newton` sigma.

    A parameter is unobservable when either the sandwich or the Gauss-Newton covariance puts
    its sigma beyond OBSERVABLE_FRACTION of its box: a direction the Jacobian barely sees has
    near-zero scores too, so the sandwich alone could call it known.
    """
    _, s, vt = np.linalg.svd(solution.jacobian, full_matrices=False)
    s_max = float(s[0]) if s.size and s[0] > 0 else 1.0
    b = _bread_of(s, vt)  # one SVD for the singular values, the sandwich and Gauss-Newton
    scores = left_out_scores(solution, b)
    cov_x = _bartlett(scores, b, lags)
    few = effective_pairs(solution, b) < MIN_EFFECTIVE_PAIRS
    if lags is None and lag1_guard is not None:  # lag 1 counted in full, guarded
        guard = np.where(few, max(lag1_guard, FEW_PAIRS_GUARD), lag1_guard)
        cov_x = lag1_guarded(scores, b, cov_x, guard)
    gn = np.diag(b) * solution.sigma2  # Gauss-Newton's variances
    sw = np.diag(cov_x)
    if few.any():
        floor = lag1_gauss_newton(solution, b)
        cov_x = with_variances(cov_x, np.where(few, np.maximum(floor, sw), sw))
    cov = cov_x * np.outer(box.half, box.half)
    std_x = np.sqrt(np.maximum(np.diag(cov_x), gn))
    std = {n: float(v) for n, v in zip(box.names, np.sqrt(np.diag(cov)), strict=True)}
    unobservable = tuple(
        n for n, v in zip(box.names, std_x, strict=True) if v > OBSERVABLE_FRACTION
    )
    at_edge = tuple(n for n, v in zip(box.names, solution.x, strict=True) if abs(v) > EDGE)
    return Uncertainty(std, cov, s / s_max, unobservable, at_edge)
