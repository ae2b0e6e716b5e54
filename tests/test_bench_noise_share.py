"""bench.noise_share: the simulator's separate noise stream, the split of z^2 into what the
noise changes and what the world fixes, the paired comparison and the argument checks (the
benchmark itself runs in bench/, not here)."""

import json

import numpy as np
import pytest

from bench.common import sim_config
from bench.noise_share import compare, main, parse_settings, settings_of, shares
from drivers.sim.simulate import simulate


def test_a_noise_seed_keeps_the_world_truth_and_path_and_draws_fresh_noise():
    from dataclasses import replace

    config = sim_config("tricycle", 7, 0.02, scanner="urg04lx")
    one, two = (simulate(replace(config, noise_seed=s)) for s in (1, 2))
    assert one.true == two.true
    assert np.array_equal(one.segments, two.segments)
    assert np.array_equal(one.scan_poses, two.scan_poses)
    assert np.array_equal(one.scan_stamps, two.scan_stamps)
    assert np.array_equal(one.joint_stamps, two.joint_stamps)
    assert not np.array_equal(one.joint_positions, two.joint_positions)
    finite = np.isfinite(one.scan_ranges) & np.isfinite(two.scan_ranges)
    assert np.mean(one.scan_ranges[finite] != two.scan_ranges[finite]) > 0.5
    # The default: one stream, the same draws as before the option existed.
    assert np.array_equal(simulate(config).scan_ranges, simulate(config).scan_ranges)


def _records(offsets: np.ndarray, draws: int, rng: np.random.Generator) -> list[dict]:
    return [{"world": w, "draw": d, "failure": "",
             "error": {"p": float(o + rng.normal())}, "sigma": {"p": 1.0}}
            for w, o in enumerate(offsets) for d in range(draws)]


def test_shares_split_what_the_world_fixes_from_what_the_noise_changes():
    rng = np.random.default_rng(4)
    fixed = _records(rng.normal(0.0, 0.5, 300), 4, rng)  # z = world offset (var 0.25) + noise
    row = shares(fixed)["p"]
    assert row["runs"] == 1200 and row["worlds"] == 300
    assert row["within"] == pytest.approx(1.0, abs=0.1)
    assert row["fixed"] == pytest.approx(0.25, abs=3 * row["fixed_se"])
    assert row["fixed_se"] < 0.06
    assert row["z2"] == pytest.approx(row["within"] + row["fixed"], abs=0.1)
    noise_only = shares(_records(np.zeros(300), 4, rng))["p"]
    assert abs(noise_only["fixed"]) < 3 * noise_only["fixed_se"]


def test_shares_leave_out_failed_runs_and_worlds_with_one_draw():
    rng = np.random.default_rng(5)
    records = _records(np.zeros(3), 2, rng)
    records[0]["failure"] = "too few pairs"  # world 0 keeps one draw: left out
    assert shares(records)["p"]["worlds"] == 2


def test_compare_pairs_runs_by_world_and_draw():
    rng = np.random.default_rng(6)
    before = _records(np.zeros(5), 2, rng)
    after = [dict(r, error={"p": r["error"]["p"] + 0.5}, sigma={"p": 2.0}) for r in before]
    after = after[1:]  # one run missing after: not paired
    row = compare(before, after)["p"]
    assert row["runs"] == 9
    assert row["change_mean"] == pytest.approx(0.5) and row["change_rms"] == pytest.approx(0.5)
    assert row["sigma_ratio"] == pytest.approx(2.0)
    paired = before[1:]
    e_before = np.array([r["error"]["p"] for r in paired])
    assert row["z2_before"] == pytest.approx(np.mean(e_before**2))
    assert row["z2_after"] == pytest.approx(np.mean(((e_before + 0.5) / 2.0) ** 2))


def test_settings_go_where_they_belong_typed_as_their_defaults():
    overrides = parse_settings(["refine_iterations=12", "refine_matches=false",
                                "line_kernel_sigmas=4"])
    assert overrides == {"top": {"refine_matches": False},
                         "match": {"refine_iterations": 12, "line_kernel_sigmas": 4.0}}
    settings = settings_of(overrides)
    assert settings.match.refine_iterations == 12 and not settings.refine_matches


@pytest.mark.parametrize("item, named", [("nosuch=1", "nosuch"), ("refine_iterations=x", "x"),
                                         ("refine_matches=maybe", "maybe"),
                                         ("refine_iterations", "NAME=VALUE"),
                                         ("match=1", "match")])
def test_bad_settings_are_named(item, named):
    with pytest.raises(ValueError, match=named):
        parse_settings([item])


@pytest.mark.parametrize("argv", [["--worlds", "1"], ["--draws", "1"], ["--condition", "-1"],
                                  ["--set", "nosuch=1"], ["--scanner", "lms"]])
def test_bad_arguments_exit_2(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert "error" in capsys.readouterr().err


def test_compare_names_a_file_that_is_not_a_result(tmp_path, capsys):
    good = tmp_path / "good.json"
    good.write_text(json.dumps({"records": []}))
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"records": [{"error": {}}]}))  # no world and draw
    for pair in ([str(good), str(tmp_path / "missing.json")], [str(good), str(bad)]):
        with pytest.raises(SystemExit) as exc:
            main(["--compare", *pair])
        assert exc.value.code == 2
        assert "not a bench.noise_share result" in capsys.readouterr().err
