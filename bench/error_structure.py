"""The structure of the pairs' errors in dumped runs: what one run's sigma can and cannot see.

    python -m bench.error_structure DIR [DIR ...] [--lags L]

Each DIR holds the runs of one model and scanner dumped by ``python -m bench.coverage
--dump DIR``. Each pair p moves the estimate by its influence u_p = (J^T J)^-1 J_p^T e_p
(the estimate's error is minus the sum of them). Per folder, pooled over the parameters
and runs:

- the autocorrelation of u at lags 1..L, twice: with e_p the pair's error at the true
  parameters (linearised: r_p + J_p (x_true - x)), which only a simulation knows; and with
  the leverage-adjusted residuals the engine's sandwich uses (calib.uncertainty);
- the long-run ratio E[(sum_p u_p)^2] / E[sum_p u_p^2]: the estimate's variance over what
  independent pairs would give. With the errors MA(1) (consecutive pairs share a key scan,
  nothing longer) it is 1 + 2 rho_1; more means a correlation at longer lags.

Then the coverage cells within 2 binomial standard errors of the ideal (as bench.coverage
counts them) for the reported sigma (lag 1 in full, guarded: calib.uncertainty), for the
Bartlett sandwich alone (the engine's before the guard, :func:`bartlett_std`), and for one
candidate, the pooled lag-1 sigma (:func:`pooled_lag1_std`): the Bartlett covariance
rescaled so that its lag-1 credit is the median over the parameters of their scores'
lag-1 autocorrelation.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass

import numpy as np

from bench.common import table
from bench.coverage import (
    IDEAL,
    LEVELS,
    Dump,
    binomial_se,
    coverage,
    dump_record,
    load_dumps,
)
from calib.solve import Box, Solution
from calib.uncertainty import (
    MIN_EFFECTIVE_PAIRS,
    andrews_bandwidth,
    assess,
    bread,
    effective_pairs,
    left_out_scores,
    newey_west,
)

# The pooled lag-1 autocorrelation is clipped here: -0.5 would call the estimate exact.
POOLED_RHO = (-0.35, 0.3)


def influences(solution: Solution, errors: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per pair, its influence on the estimate (P, n): b J_p^T e_p for the pair errors
    ``errors`` (P, rows); ``b`` is (J^T J)^-1."""
    n_pairs, rows = errors.shape
    jac = solution.jacobian.reshape(n_pairs, rows, -1)
    return np.einsum("pkn,pk->pn", jac, errors) @ b


def errors_at_truth(solution: Solution, x_true: np.ndarray) -> np.ndarray:
    """Each pair's residuals at the true parameters (P, rows), linearised about the fit."""
    shift = solution.jacobian @ (x_true - solution.x)
    return solution.residuals + shift.reshape(solution.residuals.shape)


def autocorrelation(u: np.ndarray, lags: int) -> np.ndarray:
    """Per lag 1..``lags`` and parameter (lags, n): sum_p u_p u_{p+lag} / sum_p u_p^2 (about
    zero, not the sample mean: the errors' mean is zero)."""
    power = np.maximum(np.sum(u * u, axis=0), 1e-300)
    out = np.zeros((lags, u.shape[1]))
    for lag in range(1, min(lags, len(u) - 1) + 1):
        out[lag - 1] = np.sum(u[lag:] * u[:-lag], axis=0) / power
    return out


def long_run_ratio(u: np.ndarray) -> np.ndarray:
    """Per parameter: (sum_p u_p)^2 / sum_p u_p^2."""
    return np.sum(u, axis=0) ** 2 / np.maximum(np.sum(u * u, axis=0), 1e-300)


def bartlett_std(d: Dump) -> np.ndarray:
    """The sigma (scaled) of the Bartlett sandwich alone, floored as the engine floors it
    (calib.uncertainty.assess without its lag-1 guard)."""
    box = Box(tuple(d.names), np.zeros(len(d.names)), np.ones(len(d.names)), {})
    return np.array(list(assess(d.solution, box, lag1_guard=None).std.values()))


def pooled_lag1_std(solution: Solution) -> np.ndarray:
    """The candidate sigma (scaled): the engine's Bartlett sandwich (calib.uncertainty,
    before its lag-1 guard and Gauss-Newton floor), times (1 + 2 rho) / its mean ratio to
    the lag-0 variance, rho the median over the parameters of their scores' lag-1
    autocorrelation (clipped to POOLED_RHO); floored as the engine floors it."""
    b = bread(solution)
    scores = left_out_scores(solution, b)
    c = scores @ b
    lag0 = np.sum(c * c, axis=0)
    usable = lag0 > 0
    rho = float(np.median(np.sum(c[1:] * c[:-1], axis=0)[usable] / lag0[usable]))
    rho = min(max(rho, POOLED_RHO[0]), POOLED_RHO[1])
    bartlett = np.diag(b @ newey_west(scores, andrews_bandwidth(scores)) @ b)
    factor = (1.0 + 2.0 * rho) / float(np.mean(bartlett[usable] / lag0[usable]))
    n_pairs = len(scores)
    var = bartlett * factor * n_pairs / max(n_pairs - len(solution.x), 1)
    gn = np.diag(b) * solution.sigma2
    few = effective_pairs(solution, b) < MIN_EFFECTIVE_PAIRS
    return np.sqrt(np.where(few, np.maximum(var, gn), var))


@dataclass(frozen=True)
class Structure:
    """Pooled over the parameters and runs of one folder: the autocorrelation of the pairs'
    influence at lags 1..L (from the errors at the truth, and from the engine's residual
    scores) and the long-run ratio E[(sum u)^2] / E[sum u^2] at the truth."""

    truth_acf: np.ndarray
    score_acf: np.ndarray
    long_run_ratio: float


def structure(dumps: list[Dump], lags: int) -> Structure:
    """The error structure of the dumped runs ``dumps`` (:class:`Structure`)."""
    truth_acf, score_acf, ratio = [], [], []
    for d in dumps:
        s = d.solution
        b = bread(s)
        u = influences(s, errors_at_truth(s, d.x_true), b)
        truth_acf.append(autocorrelation(u, lags))
        ratio.append(long_run_ratio(u))
        score_acf.append(autocorrelation(left_out_scores(s, b) @ b, lags))
    return Structure(np.mean(np.hstack(truth_acf), axis=1),
                     np.mean(np.hstack(score_acf), axis=1), float(np.mean(np.concatenate(ratio))))


def cells_within(records: list[dict]) -> tuple[list[int], int]:
    """Per level (1, 2, 3 sigma), the parameters whose coverage over ``records``
    (bench.coverage's :func:`dump_record`) lies within 2 binomial standard errors of the
    ideal, and the parameters scored."""
    cov = coverage(records)
    ok = [0, 0, 0]
    for row in cov.values():
        for i, (k, p) in enumerate(zip(LEVELS, IDEAL, strict=True)):
            if abs(row[f"within_{k:.0f}sigma"] - p) <= 2.0 * binomial_se(p, row["runs"]):
                ok[i] += 1
    return ok, len(cov)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("dirs", nargs="+", metavar="DIR", help="runs dumped by bench.coverage")
    ap.add_argument("--lags", type=int, default=6, help="lags shown (default: %(default)s)")
    args = ap.parse_args(argv)
    if args.lags < 1:
        ap.error("--lags must be at least 1")
    rows, cells = [], []
    for directory in args.dirs:
        try:
            dumps = load_dumps([directory])
        except ValueError as exc:
            ap.error(str(exc))
        st = structure(dumps, args.lags)
        rows.append([directory, len(dumps), *(f"{a:+.3f} / {s:+.3f}" for a, s in
                                             zip(st.truth_acf, st.score_acf, strict=True)),
                     f"{st.long_run_ratio:.2f}", f"{1.0 + 2.0 * st.truth_acf[0]:.2f}"])
        reported, n = cells_within([dump_record(d) for d in dumps])
        bartlett, _ = cells_within([dump_record(d, bartlett_std(d)) for d in dumps])
        pooled, _ = cells_within([dump_record(d, pooled_lag1_std(d.solution)) for d in dumps])
        cells.append([directory, n, *("/".join(map(str, c)) for c in (reported, bartlett, pooled))])
    lag_heads = [f"lag {k}: truth / scores" for k in range(1, args.lags + 1)]
    print(table(("runs of", "runs", *lag_heads, "long-run ratio", "1 + 2 rho_1"), rows))
    print()
    n_runs = min(r[1] for r in rows)
    print(f"Parameters within 2 binomial SE of the ideal in 1/2/3 sigma "
          f"(at {n_runs} runs: ±{200 * binomial_se(IDEAL[0], n_runs):.1f} / "
          f"±{200 * binomial_se(IDEAL[1], n_runs):.1f} / "
          f"±{200 * binomial_se(IDEAL[2], n_runs):.1f} %)")
    print(table(("runs of", "parameters", "reported sigma", "Bartlett alone",
                 "pooled lag-1 sigma"), cells))
    return 0


if __name__ == "__main__":
    sys.exit(main())
