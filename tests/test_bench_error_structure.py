"""bench.error_structure on synthetic linear runs whose pair errors have a known structure."""

from __future__ import annotations

import numpy as np
import pytest

from bench.coverage import load_dumps
from bench.error_structure import bartlett_std, main, pooled_lag1_std, structure
from calib.solve import Box
from calib.uncertainty import assess

# A constant Jacobian (3 rows a pair, 2 parameters): each parameter's influence is then a
# fixed mix of the rows' errors and has their autocorrelation.
JACOBIAN = np.array([[1.0, 0.2], [0.3, 1.0], [0.5, 0.5]])
PAIRS = 100


def _errors(rng, slow: float) -> np.ndarray:
    """Pair errors (PAIRS, 3): w_{p+1} - w_p + eta_p (consecutive pairs share w: lag-1
    autocorrelation -1/3, none beyond), plus ``slow`` times an AR(1) drift (phi 0.95)."""
    w = rng.normal(size=(PAIRS + 1, 3))
    e = w[1:] - w[:-1] + rng.normal(size=(PAIRS, 3))
    drift = np.zeros((PAIRS, 3))
    drift[0] = rng.normal(size=3)
    for p in range(1, PAIRS):
        drift[p] = 0.95 * drift[p - 1] + np.sqrt(1 - 0.95**2) * rng.normal(size=3)
    return e + slow * drift


def _dump_runs(directory, runs: int, slow: float, seed: int) -> None:
    """``runs`` least-squares fits of the linear model, dumped as bench.coverage does."""
    rng = np.random.default_rng(seed)
    jac = np.tile(JACOBIAN, (PAIRS, 1))
    x_true = np.array([0.05, -0.1])
    for k in range(runs):
        e = _errors(rng, slow)
        x = x_true - np.linalg.lstsq(jac, e.reshape(-1), rcond=None)[0]  # r = e + J (x - x_true)
        residuals = e + (jac @ (x - x_true)).reshape(PAIRS, 3)
        np.savez(directory / f"{k}.npz", jacobian=jac, residuals=residuals, x=x,
                 x_true=x_true, half=np.array([0.01, 0.02]), names=np.array(["a", "b"]))


def test_ma1_errors_read_as_ma1_and_a_slow_drift_as_more_than_lag_1(tmp_path):
    ma1, drifting = tmp_path / "ma1", tmp_path / "drifting"
    ma1.mkdir()
    drifting.mkdir()
    _dump_runs(ma1, 80, slow=0.0, seed=1)
    _dump_runs(drifting, 80, slow=0.6, seed=2)

    st = structure(load_dumps([str(ma1)]), lags=4)
    assert st.truth_acf[0] == pytest.approx(-1 / 3, abs=0.04)
    assert np.all(np.abs(st.truth_acf[1:]) < 0.04)
    # The residual scores see lag 1 slightly more negative: the fit absorbs their sum.
    assert st.score_acf[0] < st.truth_acf[0]
    assert st.long_run_ratio == pytest.approx(1 + 2 * st.truth_acf[0], abs=0.12)

    st = structure(load_dumps([str(drifting)]), lags=4)
    assert np.all(st.truth_acf[1:] > 0.04)  # the drift correlates every lag
    assert st.long_run_ratio > 1 + 2 * st.truth_acf[0] + 0.3


def test_lag1_sigmas_are_narrower_than_bartletts_on_ma1_errors(tmp_path):
    _dump_runs(tmp_path, 80, slow=0.0, seed=3)
    z_pooled, z_bartlett, z_reported = [], [], []
    for d in load_dumps([str(tmp_path)]):
        error = d.solution.x - d.x_true
        z_pooled += list(error / pooled_lag1_std(d.solution))
        z_bartlett += list(error / bartlett_std(d))
        reported = assess(d.solution, Box(("a", "b"), np.zeros(2), np.ones(2), {}))
        z_reported += list(error / np.sqrt(np.diag(reported.covariance)))
    # MA(1) at -1/3: the Bartlett sandwich (lag 1 weighed by less than 1) is too wide; the
    # pooled lag-1 credit and the engine's guarded lag 1 bring the z-scores' spread nearer 1.
    assert np.std(z_bartlett) < np.std(z_pooled) - 0.05
    assert np.std(z_bartlett) < np.std(z_reported) - 0.03
    assert 0.8 < np.std(z_pooled) < 1.2 and 0.8 < np.std(z_reported) < 1.2


def test_main_prints_both_tables_and_rejects_a_folder_without_dumps(tmp_path, capsys):
    runs = tmp_path / "runs"
    runs.mkdir()
    _dump_runs(runs, 5, slow=0.0, seed=4)
    assert main([str(runs), "--lags", "2"]) == 0
    out = capsys.readouterr().out
    assert "lag 2: truth / scores" in out and "pooled lag-1 sigma" in out
    assert "Bartlett alone" in out
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(SystemExit) as exc:
        main([str(empty)])
    assert exc.value.code == 2
    assert "no dumped runs" in capsys.readouterr().err
