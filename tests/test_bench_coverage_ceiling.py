"""bench.coverage_ceiling: the held-out constant sigma's arithmetic, that it tells Gaussian
errors from heavy-tailed ones, its reading of dump folders and its refusals."""

import json

import numpy as np
import pytest
from scipy import stats

from bench.coverage import write_study
from bench.coverage_ceiling import Scored, held_out, main, read_study, scored_runs


def _scored(errors, seed_set: int, sigma: float = 1.0, group=("nav350", "tricycle", "p", 0.01)):
    return [Scored(group, seed_set, seed_set + i, float(e), sigma) for i, e in enumerate(errors)]


def test_each_set_is_scored_against_the_rms_of_the_others():
    runs = _scored([1.0, -1.0, 2.0, -2.0], 100, sigma=1.5) + _scored([3.0, -3.0], 200, sigma=4.0)
    row = held_out(runs)["nav350"]
    # Set 100 against set 200's RMS 3: all four within 1 sigma. Set 200 against set 100's
    # RMS sqrt(2.5) = 1.58: both at 1.9 sigma, within 2 but not 1.
    assert row["runs"] == 6
    assert row["constant"] == pytest.approx([4 / 6, 1.0, 1.0])
    # Today's sigma as given: 1/1.5, 2/1.5 (twice each) and 3/4.
    assert row["today"] == pytest.approx([4 / 6, 1.0, 1.0])
    ideal_1 = (4 * (1 - 2 * stats.t.sf(1.0, 2)) + 2 * (1 - 2 * stats.t.sf(1.0, 4))) / 6
    assert row["ideal_reference"][0] == pytest.approx(ideal_1)
    assert row["ideal"][2] == pytest.approx(0.9973, abs=1e-4)


def test_it_tells_gaussian_errors_from_heavy_tailed_ones():
    rng = np.random.default_rng(22)
    n = 20000
    gauss = _scored(rng.normal(size=n), 1) + _scored(rng.normal(size=n), 2)
    heavy = _scored(rng.laplace(scale=1 / np.sqrt(2), size=n), 1) + _scored(
        rng.laplace(scale=1 / np.sqrt(2), size=n), 2)
    g, h = held_out(gauss)["nav350"], held_out(heavy)["nav350"]
    se = np.sqrt(0.0027 * (1 - 0.0027) / (2 * n))
    assert abs((1 - g["constant"][2]) - (1 - g["ideal_reference"][2])) < 4 * se
    assert (1 - h["constant"][2]) > 3 * (1 - h["ideal_reference"][2])  # Laplace: 1.4 % beyond


def _dump(directory, seed: int, error: float) -> None:
    """A one-parameter dump whose error is ``error`` (scaled by half 1.0)."""
    directory.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    np.savez(directory / f"{seed}.npz", jacobian=rng.normal(size=(60, 1)),
             residuals=rng.normal(size=(20, 3)), x=np.array([error]), x_true=np.array([0.0]),
             half=np.array([1.0]), names=np.array(["wheel_diameter"]))


def _study(root, name: str, first: int | None, runs: int, stops: int = 0):
    directory = root / name
    for k in range(runs):
        _dump(directory, (first or 50) + k, 0.1 * (k + 1))
    if first is None:
        (directory / "study.json").write_text(json.dumps({"model": "tricycle",
                                                          "scanner": "urg04lx"}))
    else:
        write_study(str(directory), "tricycle", "urg04lx", first, stops)
    return str(directory)


def test_folders_are_read_with_their_runs_numbered_from_the_first_seed(tmp_path, capsys):
    a = _study(tmp_path, "a", 1000, 6)
    b = _study(tmp_path, "b", None, 6)  # dumped before the first seed was written: from 50
    assert read_study(a).first_seed == 1000 and read_study(b).first_seed is None
    runs = scored_runs([read_study(a), read_study(b)])
    noise = {(r.seed_set, r.seed): r.group[3] for r in runs}
    assert noise[(1000, 1000)] == 0.005 and noise[(1000, 1001)] == 0.01
    assert noise[(1000, 1005)] == 0.02 and noise[(50, 52)] == 0.02
    assert {r.seed_set for r in runs} == {1000, 50}
    assert main([a, b]) == 0
    out = capsys.readouterr().out
    assert "**urg04lx: 12 parameter-runs**" in out and "constant sigma per condition" in out


@pytest.mark.parametrize("case, says", [
    ("one set", "one seed set only"),
    ("no study", "missing"),
    ("bad study", "not a study file"),
    ("mixed stops", "mix manoeuvres"),
    ("seed before first", "precedes its first"),
])
def test_bad_folders_exit_2_naming_what_is_wrong(tmp_path, capsys, case, says):
    a = _study(tmp_path, "a", 1000, 3)
    if case == "one set":
        dirs = [a]
    elif case == "no study":
        _dump(tmp_path / "b", 7, 0.1)
        dirs = [a, str(tmp_path / "b")]
    elif case == "bad study":
        b = _study(tmp_path, "b", 2000, 3)
        (tmp_path / "b" / "study.json").write_text("[1, 2")
        dirs = [a, b]
    elif case == "mixed stops":
        dirs = [a, _study(tmp_path, "b", 2000, 3, stops=2)]
    else:
        b = _study(tmp_path, "b", 2000, 3)
        _dump(tmp_path / "b", 1999, 0.1)
        dirs = [a, b]
    with pytest.raises(SystemExit) as exc:
        main(dirs)
    assert exc.value.code == 2
    assert says in capsys.readouterr().err
