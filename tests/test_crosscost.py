"""CrossCost: laser B's matched pose in laser A's frame against the parameters' prediction;
stacked after the lasers' pairs in LasersCost, whitened by its own noise."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from calib.cost import PairCost
from calib.crosscost import CrossCost
from calib.crossreport import relative_pose
from calib.models import get_model
from calib.motions import laser_of_robot
from calib.multicost import LasersCost
from calib.odometry import Odometry
from calib.solve import Box, Optimiser
from calib.uncertainty import assess
from contract.params import laser_pose
from contract.se2 import compose, inverse, relative, wrap

TRUE = {"wheel_radius_left": 0.075, "wheel_radius_right": 0.076, "wheel_separation": 0.4,
        "front.laser_x": 0.45, "front.laser_y": 0.3, "front.laser_yaw": math.radians(45),
        "rear.laser_x": -0.45, "rear.laser_y": -0.3, "rear.laser_yaw": math.radians(-135),
        "front.time_offset": 0.0, "rear.time_offset": 0.0}
LASER_NOISE = {"front": 0.002, "rear": 0.003}
CROSS_NOISE = 0.0005


@pytest.fixture(scope="module")
def odometry():
    t = np.arange(0.0, 60.0, 0.04)
    left = np.cumsum(np.full(len(t), 0.04 * 3.0))
    right = np.cumsum(np.full(len(t), 0.04 * 3.0) * (1.0 + 0.3 * np.sin(t / 5.0)))
    return Odometry(get_model("differential"), t, np.column_stack((left, right)))


def _pairs(odometry, name, rng):
    times = np.linspace(0.5, 59.5, 120)
    poses = odometry.poses_at(times, TRUE)
    pairs = np.column_stack((np.arange(119), np.arange(1, 120)))
    motion = laser_of_robot(np.array(laser_pose(TRUE, name)),
                            relative(poses[pairs[:, 0]], poses[pairs[:, 1]]))
    motion += rng.normal(0.0, LASER_NOISE[name], motion.shape)
    return PairCost(odometry, times, pairs, motion)


def _cross(odometry, rng, n=60):
    """Rear's scans 37 ms after front's: rear's true pose in front's frame, the robot's
    motion between the two instants included, with CROSS_NOISE of error."""
    ta = np.linspace(1.0, 59.0, n)
    tb = ta + 0.037
    robot = relative(odometry.poses_at(ta, TRUE), odometry.poses_at(tb, TRUE))
    xa, xb = np.array(laser_pose(TRUE, "front")), np.array(laser_pose(TRUE, "rear"))
    motion = compose(compose(inverse(xa), robot), xb)
    motion += rng.normal(0.0, CROSS_NOISE, motion.shape)
    return CrossCost(odometry, "front", "rear", ta, tb, motion)


@pytest.fixture()
def parts(odometry):
    rng = np.random.default_rng(1)
    return [_pairs(odometry, "front", rng), _pairs(odometry, "rear", rng)], _cross(odometry, rng)


def test_the_prediction_is_the_true_relative_pose_and_follows_each_parameter(parts):
    _, cross = parts
    err = cross.pair_errors(TRUE)
    assert np.abs(err).max() < 5 * CROSS_NOISE
    turned = dict(TRUE, **{"rear.laser_yaw": TRUE["rear.laser_yaw"] + 0.01})
    assert np.allclose(cross.pair_errors(turned)[:, 2] - err[:, 2], 0.01)
    late = dict(TRUE, **{"rear.time_offset": 0.02})  # rear's scans 20 ms earlier in truth
    moved = np.hypot(*(cross.pair_errors(late) - err)[:, :2].T)
    assert np.median(moved) > 1e-3  # the robot's motion over 20 ms (about 3 mm)
    assert cross.residuals(TRUE).shape == (60, 3)
    assert replace(cross, use_heading=False).residuals(TRUE).shape == (60, 2)


def test_the_cross_rows_follow_the_pairs_and_have_their_own_noise(parts):
    pairs, cross = parts
    cost = LasersCost(("front", "rear"), pairs, cross=[cross])
    rows = cost.residuals(TRUE).shape[0]
    assert rows == 238 + 60 == len(cost.pairs)  # the optimiser's rows: one a residual row
    assert cost.n_pairs == 238 and cost.pair_errors(TRUE).shape == (238, 3)
    by = cost.split(np.arange(rows))
    assert len(by["front"]) == len(by["rear"]) == 119
    (mine,) = cost.cross_rows(np.arange(rows))
    assert mine.tolist() == list(range(238, 298))
    cost.estimate_noise(TRUE, np.ones(rows, dtype=bool))
    assert cost.cross[0].sigma_position == pytest.approx(CROSS_NOISE, rel=0.3)
    assert cost.parts[1].sigma_position == pytest.approx(LASER_NOISE["rear"], rel=0.3)
    assert cross.sigma_position == 0.002  # the caller's term is not the cost's copy


def test_the_cross_term_shrinks_the_relative_pose_sigma(parts):
    pairs, cross = parts
    initial = dict(TRUE, wheel_separation=0.41)
    initial["rear.laser_yaw"] += math.radians(1.0)
    initial["front.laser_x"] += 0.01
    estimated = ("wheel_separation", "front.laser_x", "front.laser_y", "front.laser_yaw",
                 "rear.laser_x", "rear.laser_y", "rear.laser_yaw")
    bounds = {n: 0.0 for n in TRUE} | {n: 0.05 for n in estimated}
    box = Box.from_spec(initial, bounds)
    sigma, found = {}, {}
    for name, terms in (("without", []), ("with", [cross])):
        cost = LasersCost(("front", "rear"), pairs, cross=terms)
        solution = Optimiser(cost, box).run()
        unc = assess(solution, box)
        found[name], sigma[name] = relative_pose(box.params(solution.x), "front", "rear", box,
                                                 unc.covariance)
    assert np.all(sigma["with"] < 0.5 * sigma["without"]), sigma
    truth = relative(np.array(laser_pose(TRUE, "front")), np.array(laser_pose(TRUE, "rear")))
    for name in sigma:  # each within 4 sigma of the truth
        err = found[name] - truth
        err[2] = wrap(err[2])
        assert np.all(np.abs(err) < 4 * sigma[name]), name
