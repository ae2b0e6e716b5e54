"""End-to-end accuracy against ground truth (simulated) and the published real calibration."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from agent.robotfile import load_robot
from calib.calibrate import InsufficientData, calibrate
from contract.log import load_log, read_log
from drivers.sim.manoeuvre import Spiral
from drivers.sim.truth import TOLERANCE, errors, load_truth


def run(log_path, robot_path):
    spec = load_robot(robot_path)
    return spec, calibrate(load_log(log_path, spec), spec)


def assert_within_tolerance(spec, result, truth):
    errs = errors(result.parameters, truth, list(spec.estimated))
    assert set(errs) == set(spec.estimated)
    bad = {n: e for n, e in errs.items() if abs(e) > TOLERANCE[n]}
    assert not bad, f"outside tolerance: {bad}"


@pytest.mark.parametrize("name", ["sample_tricycle", "sample_differential"])
def test_simulated_samples_within_tolerance(sample_data, name):
    spec, result = run(sample_data / f"{name}.mcap", sample_data / f"{name}.robot.toml")
    assert_within_tolerance(spec, result, load_truth(sample_data / f"{name}.truth.json"))
    assert result.observable and result.cost_final < 0.1 * result.cost_initial


def test_real_censi_log_matches_published_calibration(sample_data):
    spec, result = run(
        sample_data / "censi_lstraight.mcap", sample_data / "censi_lstraight.robot.toml"
    )
    pub = json.loads((sample_data / "censi_lstraight.published.json").read_text())
    for (name, value), sd in zip(
        pub["published"].items(), pub["published_std_from_covariance"], strict=True
    ):
        floor = math.radians(0.1) if name == "laser_yaw" else 1e-4
        allowed = max(3 * sd, floor)
        assert abs(result.parameters[name] - value) <= allowed, name
    assert result.rejected_pairs > 0  # the log's bad intervals were found and dropped


SIM_CASES = [
    dict(model="tricycle", seed=11, people=0),
    dict(model="tricycle", seed=12, people=2),
    dict(model="differential", seed=21, people=0),
    dict(model="differential", seed=22, people=2),
    dict(model="tricycle", seed=13, people=1, time_offset=0.03, estimate_time_offset=True),
]


@pytest.mark.parametrize("case", SIM_CASES, ids=lambda c: "-".join(f"{v}" for v in c.values()))
def test_simulated_manoeuvre_accuracy(sim_logs, case):
    paths = sim_logs(**case)
    spec, result = run(paths["log"], paths["robot"])
    truth = load_truth(paths["truth"])
    assert_within_tolerance(spec, result, truth)
    assert not result.warnings
    # The reported uncertainty is in the right range: errors within 5 sigma.
    for name in spec.estimated:
        assert abs(result.parameters[name] - truth[name]) < 5 * result.uncertainty[name], name


def test_straight_line_only_is_unobservable(sim_logs):
    paths = sim_logs(model="differential", seed=31, spiral=Spiral(straight=True, turns=0.3))
    spec = load_robot(paths["robot"])
    log = read_log(paths["log"], joint_names=spec.joint_names())
    with pytest.raises(InsufficientData, match="unobservable") as info:
        calibrate(log, spec)
    assert "wheel_separation" in info.value.result.unobservable
    assert "turn" in str(info.value)


def test_no_motion_is_insufficient(sample_data, tmp_path):
    from contract.arrays import JointSamples, LogData

    spec = load_robot(sample_data / "sample_tricycle.robot.toml")
    stamps = np.arange(0, 200) * 40_000_000
    still = LogData(JointSamples(stamps, spec.joint_names(), np.zeros((200, 2))))
    with pytest.raises(InsufficientData, match="barely moved"):
        calibrate(still, spec)


def test_clocks_that_disagree_beyond_the_box_are_named(sim_logs):
    """Scans stamped 150 ms late with a +-50 ms time_offset box: the warning says so."""
    paths = sim_logs(time_offset=0.15, estimate_time_offset=True, seed=5)
    spec = load_robot(paths["robot"])
    try:
        result = calibrate(load_log(paths["log"], spec), spec)
    except InsufficientData as exc:
        assert exc.result is not None, exc
        result = exc.result
    assert "time_offset" in result.at_edge
    assert any("clocks disagree" in w for w in result.warnings), result.warnings


def test_a_thinned_first_pass_finds_what_every_pair_finds(sample_data):
    """A first pass over some of the pairs (``first_pass_pairs``: 200 on a long log; 30 of
    this log's ~70 here) only deskews and starts the refining pass, which matches every
    pair: the result is as accurate, within a fraction of its sigma of every pair's."""
    from dataclasses import replace

    from calib.calibrate import Settings

    name = "sample_tricycle"
    spec = load_robot(sample_data / f"{name}.robot.toml")
    log = load_log(sample_data / f"{name}.mcap", spec)
    every = calibrate(log, spec)
    thinned = calibrate(log, spec, replace(Settings(), first_pass_pairs=30))
    assert "first_pass_pairs" not in every.keys and thinned.keys["first_pass_pairs"] == 30
    assert thinned.pairs >= every.pairs - 2  # the refining pass matched them all
    assert_within_tolerance(spec, thinned, load_truth(sample_data / f"{name}.truth.json"))
    for n in spec.estimated:
        gap = abs(thinned.parameters[n] - every.parameters[n])
        assert gap < 0.5 * every.uncertainty[n], n
        assert 0.9 < thinned.uncertainty[n] / every.uncertainty[n] < 1.1, n
