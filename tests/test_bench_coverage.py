"""bench.coverage's arithmetic (shares within k sigma, z-scores, binomial error) and its
argument checks; the benchmark itself runs in bench/, not here."""

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from bench.coverage import (
    IDEAL,
    binomial_se,
    cases,
    combine,
    coverage,
    dumped_records,
    dumped_study,
    main,
    write_study,
)
from calib.solve import Box, Solution
from calib.uncertainty import assess
from drivers.sim.drive import Stop


def _record(error: float, sigma: float, failure: str = "") -> dict:
    return {"failure": failure, "error": {"p": error}, "sigma": {"p": sigma}, "case": {"seed": 1}}


def test_coverage_counts_the_truth_within_1_2_3_sigma_and_the_z_score():
    records = [_record(e, 2.0) for e in (0.5, -1.5, 3.0, -5.0, 7.0)]  # z 0.25 -0.75 1.5 -2.5 3.5
    records.append(_record(100.0, 1.0, failure="too few pairs"))  # failed: not scored
    row = coverage(records)["p"]
    assert row["runs"] == 5
    assert row["within_1sigma"] == pytest.approx(0.4)
    assert row["within_2sigma"] == pytest.approx(0.6)
    assert row["within_3sigma"] == pytest.approx(0.8)
    assert row["z_mean"] == pytest.approx((0.25 - 0.75 + 1.5 - 2.5 + 3.5) / 5)


def test_binomial_error_and_the_ideal_shares():
    assert [round(p, 3) for p in IDEAL] == [0.683, 0.954, 0.997]
    assert binomial_se(0.95, 200) == pytest.approx(math.sqrt(0.95 * 0.05 / 200))


def test_cases_are_distinct_seeds_with_the_conditions_in_turn():
    cs = cases("differential", "urg04lx", 4, 10)
    assert [c.config.seed for c in cs] == [10, 11, 12, 13]
    assert all(c.config.estimate_time_offset for c in cs)  # the 240-degree lag: always on
    assert [c.config.people > 0 for c in cs] == [False, True, False, True]


def test_cases_with_stops_drive_the_stop_and_go_manoeuvre_on_the_same_conditions():
    plain, stopping = cases("tricycle", "urg04lx", 2, 10), cases("tricycle", "urg04lx", 2, 10, 4)
    assert all(c.config.drive is None for c in plain)
    for a, b in zip(plain, stopping, strict=True):
        stops = [leg for leg in b.config.drive.legs if isinstance(leg, Stop)]
        assert len(stops) == 5 and all(s.seconds == 1.0 for s in stops)  # 4 inwards, 1 turn
        assert replace(b.config, drive=None) == a.config


@pytest.mark.parametrize("argv", [["--runs", "1"], ["--runs", "x"], ["--scanner", "lms"],
                                  ["--stops", "-1"], ["--stops", "2", "--pause", "0"]])
def test_bad_arguments_exit_2(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert "error" in capsys.readouterr().err


def _result_file(path, model: str, seeds: list[int], error: float) -> str:
    records = [{"failure": "", "error": {"p": error}, "sigma": {"p": 1.0},
                "diagnosis": {"sigma_before": {"p": 2.0}}, "case": {"seed": s}} for s in seeds]
    path.write_text(json.dumps({"model": model, "scanner": "nav350", "records": records}))
    return str(path)


def test_combine_takes_each_seed_once_and_scores_both_sigmas(tmp_path, capsys):
    a = _result_file(tmp_path / "a.json", "differential", [1, 2, 3], 0.5)
    b = _result_file(tmp_path / "b.json", "differential", [3, 4], 1.5)
    model, scanner, records = combine([a, b])
    assert (model, scanner) == ("differential", "nav350")
    assert [r["case"]["seed"] for r in records] == [1, 2, 3, 4]  # seed 3 once, the later one
    assert coverage(records)["p"]["within_1sigma"] == pytest.approx(0.5)
    assert coverage(records, before=True)["p"]["within_1sigma"] == pytest.approx(1.0)
    assert main(["--combine", a, b]) == 0
    assert "4 runs, seeds 1-4" in capsys.readouterr().out


def test_combine_rejects_malformed_or_mixed_files_with_exit_2(tmp_path, capsys):
    good = _result_file(tmp_path / "good.json", "differential", [1, 2], 0.5)
    other = _result_file(tmp_path / "other.json", "tricycle", [3], 0.5)
    (tmp_path / "bad.json").write_text("{not json")
    (tmp_path / "nokey.json").write_text(json.dumps({"model": "differential"}))
    for files, says in (([good, other], "not differential nav350"),
                        ([str(tmp_path / "bad.json")], "bad.json: not a bench.coverage result"),
                        ([str(tmp_path / "nokey.json")], "nokey.json: not a bench.coverage"),
                        ([str(tmp_path / "missing.json")], "missing.json")):
        with pytest.raises(SystemExit) as exc:
            main(["--combine", *files])
        assert exc.value.code == 2
        assert says in capsys.readouterr().err


def _dump(directory, seed: int, rng, truth_offset: float = 0.0) -> None:
    """A dump as ``--dump`` writes it: 40 pairs of 3 rows, 2 parameters, the fit's x, truth."""
    jacobian = rng.normal(size=(120, 2))
    residuals = rng.normal(size=(40, 3))
    x = np.array([0.1, -0.2])
    np.savez(directory / f"{seed}.npz", jacobian=jacobian, residuals=residuals, x=x,
             x_true=x - truth_offset, half=np.array([0.01, 2.0]), names=np.array(["a", "b"]))


def test_from_dumps_scores_the_dumped_solutions_with_todays_sigma(tmp_path, capsys):
    rng = np.random.default_rng(4)
    for seed in (7, 8, 9):
        _dump(tmp_path, seed, rng, truth_offset=0.001 * seed)
    records = dumped_records([str(tmp_path)])
    assert [r["case"]["seed"] for r in records] == [7, 8, 9]
    with np.load(tmp_path / "8.npz") as d:
        solution = Solution(d["x"], np.ones(40, dtype=bool), d["jacobian"], d["residuals"], 0)
        expected = assess(solution, Box(("a", "b"), np.zeros(2), d["half"], {})).std
    assert records[1]["sigma"] == pytest.approx(expected)
    assert records[1]["error"] == pytest.approx({"a": 0.008 * 0.01, "b": 0.008 * 2.0})
    assert main(["--from-dumps", str(tmp_path), "--model", "tricycle", "--scanner", "nav350"]) == 0
    assert "Coverage, tricycle, nav350: 3 runs, 0 failed" in capsys.readouterr().out


def test_from_dumps_names_the_runs_by_their_study_file(tmp_path, capsys):
    rng = np.random.default_rng(5)
    for seed in (1, 2):
        _dump(tmp_path, seed, rng)
    write_study(str(tmp_path), "skid_steer", "urg04lx")
    assert main(["--from-dumps", str(tmp_path)]) == 0
    assert "Coverage, skid_steer, urg04lx: 2 runs" in capsys.readouterr().out
    assert dumped_study([str(tmp_path)], "skid_steer", None) == ("skid_steer", "urg04lx")


def test_from_dumps_refuses_names_that_contradict_or_are_missing(tmp_path, capsys):
    rng = np.random.default_rng(6)
    a, b, bare, broken = (tmp_path / n for n in ("a", "b", "bare", "broken"))
    for folder, seed in ((a, 1), (b, 2), (bare, 3), (broken, 4)):
        folder.mkdir()
        _dump(folder, seed, rng)
    write_study(str(a), "tricycle", "urg04lx")
    write_study(str(b), "tricycle", "nav350")
    (broken / "study.json").write_text('{"model": "tricycle"')
    for argv, says in (
        (["--from-dumps", str(a), "--scanner", "nav350"],
         "--scanner nav350, but the dumped runs are of urg04lx"),
        (["--from-dumps", str(a), str(b)], "more than one scanner: nav350, urg04lx"),
        (["--from-dumps", str(bare), "--model", "tricycle"], "give --scanner"),
        (["--from-dumps", str(broken)], "study.json: not a study file"),
    ):
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code == 2
        assert says in capsys.readouterr().err


def test_from_dumps_rejects_an_empty_folder_or_a_file_not_a_dump_with_exit_2(tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "5.npz").write_bytes(b"not an npz")
    partial = tmp_path / "partial"
    partial.mkdir()
    np.savez(partial / "6.npz", x=np.zeros(2))
    for folder, says in ((empty, "empty: no dumped runs"),
                         (bad, "5.npz: not a bench.coverage dump"),
                         (partial, "6.npz: not a bench.coverage dump")):
        with pytest.raises(SystemExit) as exc:
            main(["--from-dumps", str(folder)])
        assert exc.value.code == 2
        assert says in capsys.readouterr().err
