"""Real raw scans (issue 14): gaps, key spacing from the data, honest uncertainty on the
real mines_rover log, and the simulated 240-degree lagging scanner against ground truth."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from agent.robotfile import load_robot
from calib.calibrate import InsufficientData, calibrate
from calib.pairs import make_pairs, split_at_gaps
from calib.spacing import NoiseModel, choose
from contract.log import load_log
from drivers.sim.scanner import ScannerModel
from drivers.sim.truth import TOLERANCE, errors, load_truth

# Module-scoped fixtures that calibrate or simulate: on one xdist worker, made once
pytestmark = pytest.mark.xdist_group("test_real_scans")


def test_split_at_gaps_and_no_pair_across():
    t = np.concatenate((np.arange(0, 5, 0.1), 60 + np.arange(0, 5, 0.1)))
    groups = split_at_gaps(t)
    assert groups.tolist() == [0] * 50 + [1] * 50
    keys_groups = np.array([0, 0, 0, 1, 1])
    assert make_pairs(5, "consecutive", keys_groups).tolist() == [[0, 1], [1, 2], [3, 4]]
    assert make_pairs(5, "first", keys_groups).tolist() == [[0, 1], [0, 2], [3, 4]]


def test_noise_model_and_choice():
    # Noise proportional to length: the shorter spacing; constant noise: the default.
    rng = np.random.default_rng(0)
    short, long_ = rng.normal(0, 1, (40, 3)), rng.normal(0, 1, (200, 3))
    prop = NoiseModel.fit(0.01 * short, np.full(40, 0.25), 0.02 * long_, np.full(200, 0.5))
    assert prop.position[1] > 5 * prop.position[0]
    const = NoiseModel.fit(0.01 * short, np.full(40, 0.25), 0.01 * long_, np.full(200, 0.5))
    assert const.position[1] < 0.3 * const.position[0] / 0.5
    rows = [{"segment_length": 0.25, "logdet": 10.0}, {"segment_length": 0.5, "logdet": 9.9}]
    assert choose(rows, 0.5, 7)[0]["segment_length"] == 0.5  # gain too small
    rows[0]["logdet"] = 14.0
    assert choose(rows, 0.5, 7)[0]["segment_length"] == 0.25


PARTS = ("whole", "segment 1", "segment 2")


@pytest.fixture(scope="module")
def mines(sample_data):
    """mines_rover calibrated whole and per segment (split at its gap), default settings."""
    spec = load_robot(sample_data / "mines_rover.robot.toml")
    log = load_log(sample_data / "mines_rover.mcap", spec)
    stamps = log.joints.stamps_ns
    k = int(np.argmax(np.diff(stamps)))
    logs = (log, log.between(stamps[0], stamps[k]), log.between(stamps[k + 1], stamps[-1]))
    out = {}
    for name, part in zip(PARTS, logs, strict=True):
        try:
            out[name] = (calibrate(part, spec), None)
        except InsufficientData as exc:
            out[name] = (exc.result, exc)
    return spec, out


def test_mines_rover_calibrates_observable_with_defaults(mines):
    spec, out = mines
    result, failure = out["whole"]
    assert failure is None, str(failure)
    assert result.observable and not result.unobservable and not result.at_edge
    assert abs(result.parameters["time_offset"] - 0.16) < 0.02  # the laser's data are older
    keys = result.to_json()["keys"]
    assert keys["chosen_by"] == "information" and keys["segment_length"] < 0.5
    assert keys["sigma_ratio_to_first_pass"] < 1.0  # the shorter spacing delivered: kept
    assert keys["log_segments"] == 2
    dropped = result.to_json()["dropped_pairs"]
    assert dropped["across_gap"] == 1  # the pair across the gap was never made
    assert sum(v for k, v in dropped.items() if k != "across_gap") == result.rejected_pairs


def test_mines_rover_segments_agree_within_three_sigma(mines):
    spec, out = mines
    (a, _), (b, _) = out["segment 1"], out["segment 2"]
    z = {
        n: (a.parameters[n] - b.parameters[n]) / math.hypot(a.uncertainty[n], b.uncertainty[n])
        for n in spec.estimated
    }
    print("segment disagreement in combined sigma:", {n: round(v, 2) for n, v in z.items()})
    assert all(abs(v) < 3.0 for v in z.values()), z


URG_CASES = [
    dict(model="differential", seed=1),
    dict(model="differential", seed=2),
    dict(model="tricycle", seed=1),
]


@pytest.mark.parametrize("case", URG_CASES, ids=lambda c: f"{c['model']}-{c['seed']}")
def test_simulated_240_degree_lagging_scanner(sim_logs, case):
    paths = sim_logs(
        **case,
        people=1,
        scanner=ScannerModel.urg04lx(),
        time_offset=0.16,
        estimate_time_offset=True,
        time_offset_bound=0.3,
    )
    spec = load_robot(paths["robot"])
    result = calibrate(load_log(paths["log"], spec), spec)
    truth = load_truth(paths["truth"])
    errs = errors(result.parameters, truth, list(spec.estimated))
    bad = {n: e for n, e in errs.items() if abs(e) > TOLERANCE[n]}
    assert not bad, f"outside tolerance: {bad}"
    assert result.observable
    for name in spec.estimated:  # the reported sigma is in the right range
        assert abs(errs[name]) < 5 * result.uncertainty[name], name
    noise = json.loads(paths["truth"].read_text())["scanner"]
    assert noise["beams"] == 682 and noise["period_jitter"] > 0


@pytest.mark.parametrize("seed", [2023])
def test_a_shorter_spacing_that_does_not_deliver_gives_way_to_the_first(sim_logs, seed):
    """A 240-degree scanner seed whose pilot overrates 0.25 m pairs: the refining pass at
    0.25 m pins the parameters down no better than the first pass at 0.5 m did, so the
    calibration is refined at 0.5 m and says why. Measured with each pair weighed by its
    match (MatchSettings.weigh_matches): of seeds 2005-2029 here, two chose 0.25 m, 2023
    (x1.16), which gave way, and 2025 (x0.99), which kept it. (Before the weighting only
    2011 did, x1.10.) If an engine change moves this seed, pick another the same way."""
    paths = sim_logs(
        model="differential", seed=seed, scanner=ScannerModel.urg04lx(range_sigma=0.01),
    )
    spec = load_robot(paths["robot"])
    result = calibrate(load_log(paths["log"], spec), spec)
    keys = result.to_json()["keys"]
    assert keys["sigma_ratio_to_first_pass"] >= 1.0
    assert keys["chosen_by"].startswith("default: 0.25 m gave no smaller sigma than the first")
    assert keys["segment_length"] == 0.5 and keys["first_pass_segment_length"] == 0.5
    truth = load_truth(paths["truth"])
    errs = errors(result.parameters, truth, list(spec.estimated))
    assert all(abs(e) <= TOLERANCE[n] for n, e in errs.items()), errs
