"""LasersCost: several lasers' pair costs stacked over one set of kinematic parameters,
each laser under its own pose and whitened by its own noise."""

from __future__ import annotations

import math

import numpy as np
import pytest

from calib.cost import PairCost
from calib.models import get_model
from calib.motions import laser_of_robot
from calib.multicost import LasersCost
from calib.odometry import Odometry
from calib.solve import Box, Optimiser
from calib.uncertainty import assess
from contract.se2 import relative

TRUE = {"wheel_radius_left": 0.075, "wheel_radius_right": 0.076, "wheel_separation": 0.4,
        "front.laser_x": 0.45, "front.laser_y": 0.3, "front.laser_yaw": math.radians(45),
        "rear.laser_x": -0.45, "rear.laser_y": -0.3, "rear.laser_yaw": math.radians(-135),
        "front.time_offset": 0.0, "rear.time_offset": 0.0}


def _laser_cost(odometry, name, noise, rng):
    """Pairs of a laser seeing the robot's true motion, with ``noise`` m of error."""
    times = np.linspace(0.5, 59.5, 120)
    poses = odometry.poses_at(times, TRUE)
    pairs = np.column_stack((np.arange(119), np.arange(1, 120)))
    robot = relative(poses[pairs[:, 0]], poses[pairs[:, 1]])
    x = np.array([TRUE[f"{name}.{k}"] for k in ("laser_x", "laser_y", "laser_yaw")])
    motion = laser_of_robot(x, robot)
    motion[:, :2] += rng.normal(0.0, noise, (len(pairs), 2))
    motion[:, 2] += rng.normal(0.0, noise, len(pairs))
    return PairCost(odometry, times, pairs, motion)


@pytest.fixture()
def cost():
    rng = np.random.default_rng(0)
    t = np.arange(0.0, 60.0, 0.04)
    left = np.cumsum(np.full(len(t), 0.04 * 3.0))  # rad: a left wheel faster than the right
    right = np.cumsum(np.full(len(t), 0.04 * 3.0) * (1.0 + 0.3 * np.sin(t / 5.0)))
    odometry = Odometry(get_model("differential"), t, np.column_stack((left, right)))
    parts = [_laser_cost(odometry, "front", 0.001, rng), _laser_cost(odometry, "rear", 0.004, rng)]
    return LasersCost(("front", "rear"), parts)


def test_residuals_stack_each_laser_under_its_own_pose(cost):
    r = cost.residuals(TRUE)
    assert r.shape == (238, 3)
    by = cost.split(np.arange(238))
    assert list(by) == ["front", "rear"] and len(by["front"]) == len(by["rear"]) == 119
    moved = dict(TRUE, **{"rear.laser_yaw": TRUE["rear.laser_yaw"] + 0.01})
    delta = np.abs(cost.pair_errors(moved) - cost.pair_errors(TRUE)).sum(axis=1)
    assert np.all(delta[:119] == 0.0) and np.all(delta[119:] > 0.0)  # only the rear's pairs


def test_each_laser_is_whitened_by_its_own_noise(cost):
    cost.estimate_noise(TRUE, np.ones(238, dtype=bool))
    front, rear = cost.parts
    assert front.sigma_position == pytest.approx(0.001, rel=0.25)
    assert rear.sigma_position == pytest.approx(0.004, rel=0.25)
    copy = LasersCost(cost.names, cost.parts)
    copy.estimate_noise(TRUE, np.zeros(238, dtype=bool))  # a copy's noise is its own
    assert front.sigma_position == pytest.approx(0.001, rel=0.25)


def test_the_optimiser_solves_the_stacked_cost(cost):
    initial = dict(TRUE, wheel_separation=0.41, **{"rear.laser_yaw": TRUE["rear.laser_yaw"]
                                                   + math.radians(1.0)})
    bounds = {n: 0.0 for n in TRUE} | {"wheel_separation": 0.03, "rear.laser_yaw": 0.05}
    box = Box.from_spec(initial, bounds)
    solution = Optimiser(cost, box).run()
    found, sd = box.params(solution.x), assess(solution, box).std
    assert sd["wheel_separation"] < 1e-3 and sd["rear.laser_yaw"] < math.radians(0.3)
    for name in ("wheel_separation", "rear.laser_yaw"):  # the truth, within 4 sigma
        assert abs(found[name] - TRUE[name]) < 4 * sd[name], name
