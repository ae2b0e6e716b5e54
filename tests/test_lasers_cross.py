"""Cross-laser matching: two lasers' scans of the same instant matched against each other,
checked against the simulator's truth (used where the views overlap, not where not)."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from agent.robotfile import load_robot
from calib.calibrate import calibrate
from calib.crosscost import CrossCost
from calib.crossmatch import CrossMatches, CrossSettings, cross_matches, judge
from calib.keys import key_set, seconds
from calib.matching import MatchSettings
from calib.models import get_model
from calib.motions import scan_motions
from calib.odometry import Odometry
from calib.pairs import make_pairs
from calib.settings import Settings
from calib.summary import summary
from contract.log import load_log
from contract.params import laser_view
from contract.se2 import relative
from drivers.sim.lasers import LaserMount, corner_pair, fov_scanner
from drivers.sim.truth import errors, tolerance, within_tolerance

OFF = replace(Settings(), cross_laser_matching=False)


def _load(paths):
    spec = load_robot(paths["robot"])
    return spec, load_log(paths["log"], spec), json.loads(paths["truth"].read_text())["true"]


def _calibrated(paths):
    """The robot file, the truth and the calibration of a simulated log."""
    spec, log, truth = _load(paths)
    return spec, truth, calibrate(log, spec)


def _true_relative(truth, a, b):
    pose = {n: np.array([truth[f"{n}.laser_{k}"] for k in ("x", "y", "yaw")]) for n in (a, b)}
    return relative(pose[a], pose[b])


@pytest.fixture(scope="module")
def corners_log(sim_logs):
    """Front-left (+45 deg) and rear-right (-135 deg) 270-deg scanners: their views share
    two quadrants (the same arguments as test_lasers_calibrate's, one simulation)."""
    return _load(sim_logs(model="tricycle", seed=3, lasers=corner_pair(rear_time_offset=0.02),
                          estimate_time_offset=True))


@pytest.fixture(scope="module")
def corners(corners_log):
    spec, log, truth = corners_log
    return spec, truth, calibrate(log, spec), calibrate(log, spec, OFF)


def test_the_cross_matches_measure_the_true_relative_pose(corners_log):
    """At the true parameters, rear's scans matched against front's give rear's pose in
    front's frame within a fraction of a millimetre and a hundredth of a degree."""
    spec, log, truth = corners_log
    t0 = int(log.joints.stamps_ns[0])
    odometry = Odometry(get_model(spec.model), seconds(log.joints.stamps_ns, t0),
                        log.joints.positions)
    p = {**spec.initial, **{n: v for n, v in truth.items() if n in spec.initial}}
    keys = key_set(log.laser("front"), odometry, t0, laser_view(p, "front"), 0.5, 0.5)
    m = cross_matches(log, odometry, t0, "front", "rear", keys.keys, p, MatchSettings(),
                      CrossSettings(), deskew=True)
    assert m.candidates == len(keys.keys) and m.usable >= 0.8 * m.candidates
    assert np.median(m.overlap) > 0.4  # two quadrants of 270 deg
    # rear's scan nearest in time on the joint clock (10 Hz: within half a period)
    assert np.all(np.abs((m.times_b - truth["rear.time_offset"]) - m.times_a) <= 0.051)
    # the prediction carries the odometry's motion between the two scans' instants
    cost = CrossCost(odometry, "front", "rear", m.times_a[m.ok], m.times_b[m.ok], m.motion[m.ok])
    err = cost.pair_errors(p)
    assert np.abs(np.median(err[:, :2], axis=0)).max() < 0.5e-3
    assert abs(np.median(err[:, 2])) < math.radians(0.01)
    assert np.percentile(np.hypot(err[:, 0], err[:, 1]), 90) < 5e-3


def test_the_key_scans_deskewed_for_a_lasers_own_pairs_serve_its_cross_matches(corners_log):
    """scan_motions(keep_points=True) keeps front's key scans as deskewed for its pairs;
    cross_matches given them matches exactly as when it deskews them itself, and uses
    them (front's scans shifted 0.1 m ahead move every cross motion by as much)."""
    spec, log, _ = corners_log
    t0 = int(log.joints.stamps_ns[0])
    odometry = Odometry(get_model(spec.model), seconds(log.joints.stamps_ns, t0),
                        log.joints.positions)
    p = dict(spec.initial)
    front = laser_view(p, "front")
    keys = key_set(log.laser("front"), odometry, t0, front, 0.5, 0.5)
    own = scan_motions(log.lasers["front"], keys.keys, keys.times, make_pairs(len(keys.keys)),
                       odometry, t0, front, MatchSettings(), True, keep_points=True)
    assert sorted(own.key_points) == sorted(int(k) for k in keys.keys)

    def crossed(points_a=None):
        return cross_matches(log, odometry, t0, "front", "rear", keys.keys, p, MatchSettings(),
                             CrossSettings(), deskew=True, points_a=points_a)

    alone, given = crossed(), crossed(own.key_points)
    assert np.array_equal(given.motion, alone.motion) and np.array_equal(given.ok, alone.ok)
    assert np.array_equal(given.overlap, alone.overlap)
    shifted = crossed({k: v + [0.1, 0.0] for k, v in own.key_points.items()})
    both = shifted.ok & alone.ok
    assert both.sum() >= 0.8 * alone.ok.sum()
    assert np.allclose(shifted.motion[both, 0] - alone.motion[both, 0], 0.1, atol=0.01)


def test_overlapping_views_are_matched_and_used(corners):
    _, _, result, _ = corners
    cross = json.loads(json.dumps(result.to_json()))["cross_laser_matching"]
    assert cross["used"] is True
    (pair,) = cross["lasers"]
    assert (pair["a"], pair["b"]) == ("front", "rear") and pair["used"]
    assert cross["pairs"] == pair["pairs"] >= CrossSettings().min_matches
    assert pair["pairs"] <= pair["matched"] <= pair["overlapping"] <= pair["candidates"]
    assert pair["overlap_share"] > CrossSettings().min_overlap
    assert 0 < pair["noise"]["position"] < 3e-3 and 0 < pair["noise"]["heading"] < 1e-3
    assert "front-rear" in cross["reason"] and cross["why"] == cross["reason"]
    line = f"cross-laser matching: used, {cross['pairs']} matches"
    assert line in summary(result)


def test_cross_matching_shrinks_the_relative_pose_sigma(corners):
    spec, truth, with_cross, without = corners
    rows = {}
    for name, result in (("with", with_cross), ("without", without)):
        (rows[name],) = result.to_json()["cross_laser_matching"]["lasers"]
    assert not rows["without"]["used"] and "off" in rows["without"]["reason"]
    sigma = {n: np.array([r["relative_sigma"][k] for k in ("x", "y", "yaw")])
             for n, r in rows.items()}
    assert np.all(sigma["with"] < 0.7 * sigma["without"]), sigma
    assert sigma["with"][2] < 0.25 * sigma["without"][2], sigma  # yaw: several times
    true_rel = _true_relative(truth, "front", "rear")
    got = np.array([rows["with"]["relative_pose"][k] for k in ("x", "y", "yaw")])
    err = got - true_rel
    err[2] = (err[2] + math.pi) % (2 * math.pi) - math.pi
    # within 4 sigma of the truth (plus 0.1 mm / 0.002 deg of the simulated matching)
    assert np.all(np.abs(err) <= 4 * sigma["with"] + np.array([1e-4, 1e-4, 3.5e-5])), err
    # each laser's own parameters' sigma no worse, the kinematics' no worse than 5% more
    for n in spec.estimated:
        assert with_cross.uncertainty[n] <= 1.05 * without.uncertainty[n], n


def test_with_cross_matching_every_parameter_within_tolerance(corners):
    spec, truth, result, _ = corners
    assert result.observable, result.warnings
    errs = errors(result.parameters, truth, list(spec.estimated))
    assert all(within_tolerance(errs).values()), errs
    for name, err in errs.items():  # the reported sigma covers the error (4 sigma)
        assert abs(err) <= 4 * result.uncertainty[name] + 0.2 * tolerance(name), name
    estimated = result.to_json()["covariance"]["estimated"]
    assert np.shape(result.covariance) == (len(estimated), len(estimated))


@pytest.fixture(scope="module")
def apart(sim_logs):
    """A front (0 deg) and a rear (180 deg) scanner of 150 deg each: no wall seen by both."""
    mounts = (
        LaserMount("front", 0.45, 0.0, 0.0, scanner=fov_scanner(150.0, 601)),
        LaserMount("rear", -0.45, 0.0, math.pi, scanner=fov_scanner(150.0, 601), phase=0.04),
    )
    return _calibrated(sim_logs(model="differential", seed=7, lasers=mounts))


def test_views_that_do_not_overlap_are_not_matched_and_say_why(apart):
    spec, truth, result = apart
    cross = result.to_json()["cross_laser_matching"]
    assert cross["used"] is False and cross["pairs"] == 0
    (pair,) = cross["lasers"]
    assert pair["overlapping"] == 0 and pair["candidates"] > 0
    assert "do not overlap" in pair["reason"] and "do not overlap" in cross["reason"]
    assert "cross-laser matching: not used (front-rear: the views of front and rear do " \
        "not overlap" in summary(result)
    assert result.observable, result.warnings
    errs = errors(result.parameters, truth, list(spec.estimated))
    assert all(within_tolerance(errs).values()), errs


def _matches(**counts: int) -> CrossMatches:
    c = {"candidates": 50, "close": 50, "overlapping": 50, "usable": 50, **counts}
    ok = np.arange(c["overlapping"]) < c["usable"]
    return CrossMatches(
        "front", "rear", np.zeros(len(ok)), np.zeros(len(ok)), np.zeros((len(ok), 2), int),
        np.zeros((len(ok), 3)), ok, np.full(len(ok), 0.5), c["candidates"], c["close"],
        c["overlapping"],
    )


@pytest.mark.parametrize(
    ("counts", "reason"),
    [
        ({}, ""),
        ({"usable": 10}, ""),
        ({"close": 3, "overlapping": 3, "usable": 3}, "only 3 of 50 key scans of front have"),
        ({"overlapping": 4, "usable": 4}, "the views of front and rear do not overlap: 4 of 50"),
        ({"usable": 9}, "only 9 of 50 overlapping scan pairs matched (need 10)"),
    ],
)
def test_judge_needs_enough_close_overlapping_and_matched_scans(counts, reason):
    got = judge(_matches(**counts), CrossSettings())
    assert got.startswith(reason) if reason else got == ""


def test_the_report_plots_the_pairs_alone_beside_the_cross_rows(corners, tmp_path):
    from calib.report import write_plots

    _, _, result, _ = corners
    d = result.details
    assert len(d.inliers) == len(d.pairs) == len(d.errors_after)  # no cross row among them
    assert int(d.inliers.sum()) == result.pairs
    paths = write_plots(result, tmp_path)
    assert sorted(p.name for p in paths) == ["cost.png", "residuals.png"]
    assert all(p.stat().st_size > 1000 for p in paths)


@pytest.fixture(scope="module")
def three(sim_logs):
    """A corner laser (+45 deg, 270 deg of view: -90..180 deg), a nose one (0 deg, 120 deg)
    and a tail one (180 deg, 120 deg): the corner one shares walls with both, nose and tail
    none with each other."""
    mounts = (
        LaserMount("front", 0.45, 0.3, math.radians(45.0)),
        LaserMount("nose", 0.5, 0.0, 0.0, scanner=fov_scanner(120.0, 481), phase=0.03),
        LaserMount("tail", -0.5, 0.0, math.pi, scanner=fov_scanner(120.0, 481), phase=0.06),
    )
    return _calibrated(sim_logs(model="tricycle", seed=8, lasers=mounts))


def test_three_lasers_each_pair_judged_on_its_own(three):
    spec, truth, result = three
    cross = result.to_json()["cross_laser_matching"]
    rows = {(r["a"], r["b"]): r for r in cross["lasers"]}
    assert list(rows) == [("front", "nose"), ("front", "tail"), ("nose", "tail")]
    assert rows["front", "nose"]["used"] and rows["front", "tail"]["used"]
    assert not rows["nose", "tail"]["used"] and "do not overlap" in rows["nose", "tail"]["reason"]
    assert cross["used"] and cross["pairs"] == rows["front", "nose"]["pairs"] + \
        rows["front", "tail"]["pairs"]
    assert "front-nose" in cross["reason"] and "nose-tail" not in cross["reason"]
    for (a, b), row in rows.items():  # every pair's relative pose within 4 sigma
        err = np.array([row["relative_pose"][k] for k in ("x", "y", "yaw")]) \
            - _true_relative(truth, a, b)
        err[2] = (err[2] + math.pi) % (2 * math.pi) - math.pi
        sigma = np.array([row["relative_sigma"][k] for k in ("x", "y", "yaw")])
        assert np.all(np.abs(err) <= 4 * sigma + np.array([1e-4, 1e-4, 3.5e-5])), (a, b, err)
    errs = errors(result.parameters, truth, list(spec.estimated))
    assert all(within_tolerance(errs).values()), errs
