"""calib/uncertainty: the sandwich's coverage on synthetic least squares with known truth.

Each case fits a linear model to pairs whose errors are correlated as the calibration's
are (consecutive pairs sharing a key scan: lag-1 correlation negative; or positively
correlated; or a parameter resting on a few noisy pairs) and checks, over many
replications, that z = error / sigma has a standard deviation near 1 and the truth lies
within 2 sigma about 95 % of the time, where the Gauss-Newton sigma is shown to be wrong.
At 120 pairs the Bartlett kernel's known small-sample bias remains, and the bounds say so:
with negatively correlated neighbours it down-weights the lag-1 term (std z 0.81-0.83: a
little wide; counting lag 1 in full, guarded, as reported: 0.84-0.87), with positively
correlated pairs it misses part of the long-run variance (std z 1.2-1.3), in each case a
fraction of the Gauss-Newton sigma's error (0.55 and 1.5-1.7).
"""

from __future__ import annotations

import numpy as np
import pytest

from calib.solve import Box, Solution
from calib.uncertainty import (
    LAG1_GUARD,
    MIN_EFFECTIVE_PAIRS,
    andrews_bandwidth,
    assess,
    bread,
    effective_pairs,
    gauss_newton,
    lag1_gauss_newton,
    lag1_guarded,
    left_out_scores,
    ma1,
    newey_west,
    pair_scores,
    sandwich,
)

PAIRS, ROWS, PARAMS = 120, 2, 3
REPLICATIONS = 400
BOX = Box(("a", "b", "c"), np.zeros(PARAMS), np.ones(PARAMS), {})


def _fit(jac: np.ndarray, y: np.ndarray) -> Solution:
    """The least-squares solution as the optimiser returns it (residual = model - data)."""
    x, *_ = np.linalg.lstsq(jac, y, rcond=None)
    residuals = (jac @ x - y).reshape(PAIRS, ROWS)
    return Solution(x, np.ones(PAIRS, dtype=bool), jac, residuals, 0)


def _design(rng: np.random.Generator) -> np.ndarray:
    """A smooth, slowly varying per-pair Jacobian (P * ROWS, PARAMS), as along a manoeuvre."""
    t = np.linspace(0.0, 2.0 * np.pi, PAIRS)
    cols = [np.column_stack((np.cos(k * t + rng.uniform(0, 6)), np.sin(k * t)))
            for k in (1, 2, 3)]
    jac = np.stack(cols, axis=-1)  # (P, ROWS, PARAMS)
    return (jac + 0.3 * rng.normal(size=jac.shape)).reshape(PAIRS * ROWS, PARAMS)


def _shared_scan_errors(rng: np.random.Generator) -> np.ndarray:
    """e_p = u_(p+1) - u_p + v_p: each key scan's error enters its two pairs with opposite
    signs (lag-1 correlation -0.4), as scan matching's does."""
    u = rng.normal(size=(PAIRS + 1, ROWS))
    return (u[1:] - u[:-1] + 0.7 * rng.normal(size=(PAIRS, ROWS))).ravel()


def _ar1_errors(rng: np.random.Generator, rho: float = 0.5) -> np.ndarray:
    e = np.zeros((PAIRS, ROWS))
    e[0] = rng.normal(size=ROWS)
    for p in range(1, PAIRS):
        e[p] = rho * e[p - 1] + np.sqrt(1 - rho**2) * rng.normal(size=ROWS)
    return e.ravel()


def _z(make_errors, estimator, leverage: bool = False, seed: int = 1) -> np.ndarray:
    """z-scores (REPLICATIONS, PARAMS) of ``estimator``'s sigma; truth x = 0."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(REPLICATIONS):
        jac = _design(rng)
        e = make_errors(rng)
        if leverage:  # parameter c seen by 6 pairs only, and those pairs 3x as noisy
            jac = jac.reshape(PAIRS, ROWS, PARAMS)
            jac[6:, :, 2] = 0.0
            e = e.reshape(PAIRS, ROWS)
            e[:6] *= 3.0
            jac, e = jac.reshape(-1, PARAMS), e.ravel()
        solution = _fit(jac, e)
        out.append(solution.x / np.sqrt(np.diag(estimator(solution))))
    return np.array(out)


def _reported(solution: Solution) -> np.ndarray:
    return assess(solution, BOX).covariance


def _assert_honest(z: np.ndarray, std_range: tuple[float, float], min_within: float) -> None:
    """z's std within ``std_range``, the truth within 2 sigma in at least ``min_within`` of
    the replications, no bias (the mean z's standard error is 0.05)."""
    std = z.std(axis=0, ddof=1)
    within = np.mean(np.abs(z) <= 2.0, axis=0)
    assert np.all((std > std_range[0]) & (std < std_range[1])), std
    assert np.all(within >= min_within), within
    assert np.all(np.abs(z.mean(axis=0)) < 0.2), z.mean(axis=0)


def test_shared_scans_negative_correlation_covered_where_gauss_newton_is_wide():
    # 0.82: the Bartlett sandwich alone (std z 0.81-0.83) would not pass.
    _assert_honest(_z(_shared_scan_errors, _reported), (0.82, 1.1), 0.95)
    gn = _z(_shared_scan_errors, gauss_newton)
    assert np.all(gn.std(axis=0, ddof=1) < 0.65)  # Gauss-Newton: far too wide here


def test_positive_correlation_covered_where_gauss_newton_is_narrow():
    _assert_honest(_z(_ar1_errors, _reported), (0.9, 1.35), 0.87)
    gn = _z(_ar1_errors, gauss_newton)
    assert np.all(gn.std(axis=0, ddof=1) > 1.45)  # Gauss-Newton: far too narrow here
    assert np.all(np.mean(np.abs(gn) <= 2.0, axis=0) < 0.82)


def test_few_noisy_high_leverage_pairs_covered_where_plain_scores_are_narrow():
    def hc0(solution: Solution) -> np.ndarray:
        b = bread(solution)
        s = pair_scores(solution)
        return b @ newey_west(s, andrews_bandwidth(s)) @ b

    z = _z(_shared_scan_errors, _reported, leverage=True)
    _assert_honest(z, (0.75, 1.15), 0.93)
    plain = _z(_shared_scan_errors, hc0, leverage=True)
    assert plain[:, 2].std(ddof=1) > 1.2  # without the leverage correction: too narrow
    assert np.mean(np.abs(plain[:, 2]) <= 2.0) < 0.9


def test_andrews_bandwidth_grows_with_the_correlation():
    rng = np.random.default_rng(3)
    white = rng.normal(size=(400, 3))
    ar = np.zeros_like(white)
    for p in range(1, len(ar)):
        ar[p] = 0.8 * ar[p - 1] + white[p]
    assert andrews_bandwidth(white) < 3.0
    assert andrews_bandwidth(ar) > 8.0
    assert andrews_bandwidth(white[:2]) == 0.0  # too short to say: no lags
    assert andrews_bandwidth(np.zeros((50, 2))) == 0.0  # no variance: no lags


def test_explicit_lags_are_newey_west():
    rng = np.random.default_rng(4)
    solution = _fit(_design(rng), _ar1_errors(rng))
    b = bread(solution)
    s = left_out_scores(solution, b)
    meat = s.T @ s
    for lag, w in ((1, 2 / 3), (2, 1 / 3)):
        cross = s[lag:].T @ s[:-lag]
        meat += w * (cross + cross.T)
    expected = b @ meat @ b * PAIRS / (PAIRS - PARAMS)
    np.testing.assert_allclose(sandwich(solution, lags=2), expected, rtol=1e-10)


def test_left_out_scores_are_the_leave_one_pair_out_residuals():
    rng = np.random.default_rng(5)
    jac, y = _design(rng), _shared_scan_errors(rng)
    solution = _fit(jac, y)
    scores = left_out_scores(solution, bread(solution))
    for p in (0, 17, PAIRS - 1):
        keep = np.ones(PAIRS * ROWS, dtype=bool)
        keep[p * ROWS:(p + 1) * ROWS] = False
        x, *_ = np.linalg.lstsq(jac[keep], y[keep], rcond=None)
        jp = jac[~keep]
        np.testing.assert_allclose(scores[p], jp.T @ (jp @ x - y[~keep]), rtol=1e-8, atol=1e-12)


def test_a_parameter_the_pairs_do_not_see_is_unobservable():
    rng = np.random.default_rng(6)
    jac = _design(rng)
    jac[:, 2] = 1e-12 * rng.normal(size=len(jac))  # c barely moves any residual
    solution = _fit(jac, _shared_scan_errors(rng))
    unc = assess(solution, BOX)
    assert unc.unobservable == ("c",)
    assert not unc.observable


def test_a_parameter_on_few_pairs_keeps_the_pooled_lag1_floor_the_rest_do_not():
    rng = np.random.default_rng(8)
    jac = _design(rng).reshape(PAIRS, ROWS, PARAMS)
    jac[4:, :, 2] = 0.0  # c seen by 4 pairs
    jac = jac.reshape(-1, PARAMS)
    solution = _fit(jac, 0.2 * _shared_scan_errors(rng))
    b = bread(solution)
    n_eff = effective_pairs(solution, b)
    assert n_eff[2] <= 4.0 + 1e-9 and np.all(n_eff[:2] > 3 * MIN_EFFECTIVE_PAIRS)
    guarded = lag1_guarded(left_out_scores(solution, b), b, sandwich(solution, b=b))
    gn, sw = np.diag(gauss_newton(solution)), np.diag(guarded)
    floor = lag1_gauss_newton(solution, b)
    got = np.diag(assess(solution, BOX).covariance)
    assert got[2] == pytest.approx(max(floor[2], sw[2]), rel=1e-12)
    assert floor[2] < gn[2]  # the shared scans' negative lag 1, pooled over every pair
    np.testing.assert_allclose(got[:2], sw[:2], rtol=1e-12)  # no floor: the sandwich
    assert np.all(sw[:2] < gn[:2])  # ... here below Gauss-Newton (shared scans)


def test_the_pooled_lag1_floor_fits_a_parameter_on_few_neighbouring_pairs():
    """c seen by the first 6 pairs only, their errors sharing key scans: Gauss-Newton,
    blind to the negative lag 1, is a third too wide; the floor with the residuals' pooled
    lag-1 covariance is right."""
    rng = np.random.default_rng(12)
    z = []
    for _ in range(REPLICATIONS):
        jac = _design(rng).reshape(PAIRS, ROWS, PARAMS)
        jac[6:, :, 2] = 0.0
        solution = _fit(jac.reshape(-1, PARAMS), _shared_scan_errors(rng))
        floor = lag1_gauss_newton(solution, bread(solution))[2]
        z.append((solution.x[2] / np.sqrt(gauss_newton(solution)[2, 2]),
                  solution.x[2] / np.sqrt(floor)))
    std_gn, std_floor = np.std(z, axis=0)
    assert std_gn < 0.8
    assert 0.9 < std_floor < 1.1


def test_the_pooled_lag1_floor_is_the_loop_it_stands_for():
    solution, b, _, _ = _guard_case(13)
    r = solution.residuals
    jac = solution.jacobian.reshape(PAIRS, ROWS, PARAMS)
    scale = r.size / (r.size - PARAMS) / PAIRS
    s0, s1 = r.T @ r * scale, r[1:].T @ r[:-1] * scale
    meat = sum(jac[p].T @ s0 @ jac[p] for p in range(PAIRS))
    for p in range(PAIRS - 1):
        cross = jac[p + 1].T @ s1 @ jac[p]
        meat = meat + cross + cross.T
    np.testing.assert_allclose(lag1_gauss_newton(solution, b), np.diag(b @ meat @ b),
                               rtol=1e-10)


def _guard_case(seed: int) -> tuple[Solution, np.ndarray, np.ndarray, np.ndarray]:
    """A shared-scan fit: its solution, bread, left-out scores and Bartlett sandwich."""
    rng = np.random.default_rng(seed)
    solution = _fit(_design(rng), _shared_scan_errors(rng))
    b = bread(solution)
    return solution, b, left_out_scores(solution, b), sandwich(solution, b=b)


def test_lag1_is_counted_in_full_and_the_correlations_kept():
    solution, b, scores, bartlett = _guard_case(9)
    cross = scores[1:].T @ scores[:-1]
    np.testing.assert_allclose(ma1(scores), scores.T @ scores + cross + cross.T)
    lagged = np.diag(b @ ma1(scores) @ b) * PAIRS / (PAIRS - PARAMS)
    got = lag1_guarded(scores, b, bartlett)
    expected = np.maximum(lagged, LAG1_GUARD * np.diag(bartlett))
    np.testing.assert_allclose(np.diag(got), expected, rtol=1e-12)
    assert np.any(np.diag(got) < np.diag(bartlett))  # lag -0.4: Bartlett was wide
    corr = lambda c: c / np.sqrt(np.outer(np.diag(c), np.diag(c)))  # noqa: E731
    np.testing.assert_allclose(corr(got), corr(bartlett), rtol=1e-12)
    np.testing.assert_allclose(assess(solution, BOX).covariance, got, rtol=1e-12)


def test_a_lag1_estimate_far_too_negative_is_floored_by_the_guard():
    _, b, scores, bartlett = _guard_case(10)
    # Each score followed by its own negative, a little less: lag 1 near -0.5, the MA(1)
    # variance near none.
    alternating = np.repeat(scores[: PAIRS // 2], 2, axis=0)
    alternating[1::2] *= -0.98
    lagged = np.diag(b @ ma1(alternating) @ b)
    floor = LAG1_GUARD * np.diag(bartlett)
    assert np.all(lagged * PAIRS / (PAIRS - PARAMS) < floor)
    np.testing.assert_allclose(np.diag(lag1_guarded(alternating, b, bartlett)), floor)


def test_without_the_guard_or_with_lags_given_the_reported_is_bartlett():
    solution, _, _, bartlett = _guard_case(11)
    np.testing.assert_allclose(
        assess(solution, BOX, lags=2).covariance, sandwich(solution, lags=2), rtol=1e-12
    )
    without = assess(solution, BOX, lag1_guard=None).covariance
    np.testing.assert_allclose(without, bartlett, rtol=1e-12)
    assert not np.allclose(assess(solution, BOX).covariance, bartlett, rtol=1e-3)
