"""Key instants, pairing strategies, and the optimiser on a cost with a known minimum."""

from __future__ import annotations

import numpy as np
import pytest

from calib.cost import PairCost
from calib.models import get_model
from calib.odometry import Odometry
from calib.pairs import key_instants, make_pairs, spread, standstill_edges
from calib.solve import Box, Optimiser, SolveSettings, chi2_quantile
from calib.uncertainty import assess
from contract.se2 import conjugate, inverse, relative
from drivers.sim.simulate import REFERENCE


def test_key_instants_every_segment_length():
    travel = np.linspace(0, 10, 1001)
    keys = key_instants(travel, np.zeros_like(travel), 0.5, 1.0)
    np.testing.assert_allclose(np.diff(travel[keys]), 0.5, atol=0.011)
    assert keys[0] == 0 and len(keys) == 21


def test_key_instants_also_by_rotation():
    rotation = np.linspace(0, 5, 501)  # turning in place
    keys = key_instants(np.zeros_like(rotation), rotation, 0.5, 0.5)
    assert len(keys) == 11


def stop_and_go(rest: int = 10, moving: int = 101) -> tuple[np.ndarray, np.ndarray]:
    """Cumulative travel and which candidates are at rest: at rest, 0.05 m a step, at rest,
    moving again, at rest."""
    steps = np.concatenate([np.zeros(rest), np.full(moving, 0.05)] * 2 + [np.zeros(rest)])
    still = np.concatenate([np.ones(rest), np.zeros(moving)] * 2 + [np.ones(rest)]) > 0
    return np.cumsum(steps), still


def test_key_instants_where_the_robot_moves_off_and_comes_to_rest():
    travel, still = stop_and_go()
    turned = np.zeros_like(travel)
    # the last instant at rest before each start, the first at rest after each stop
    assert standstill_edges(still).tolist() == [9, 111, 120, 222]
    keys = key_instants(travel, turned, 1.0, 1.0, still)
    assert keys[0] == 9  # the first key is where the robot moves off, not the log's start
    # one key a standstill, its last instant at rest (111 to 120: no motion between)
    assert 120 in keys and 111 not in keys and keys[-1] == 222
    moved = np.diff(travel[keys])
    assert np.all(moved > 0)  # no pair lies wholly at rest
    assert np.all(moved <= 1.05 + 1e-9)  # and none longer than a segment and a step
    # without the flags, keys by travel only: the stops fall inside pairs
    plain = key_instants(travel, turned, 1.0, 1.0)
    assert plain[0] == 0 and 120 not in plain and 222 not in plain


def test_key_instants_without_standstill_as_before():
    travel = np.linspace(0, 10, 1001)
    moving = np.zeros(len(travel), dtype=bool)
    for still in (None, moving):
        keys = key_instants(travel, np.zeros_like(travel), 0.5, 1.0, still)
        assert keys.tolist() == list(range(0, 1001, 50))


@pytest.mark.parametrize(
    ("strategy", "expected"),
    [
        ("consecutive", [[0, 1], [1, 2], [2, 3]]),
        ("first", [[0, 1], [0, 2], [0, 3]]),
        ("mixed", [[0, 1], [1, 2], [2, 3], [0, 2], [1, 3]]),
    ],
)
def test_pairing_strategies(strategy, expected):
    assert make_pairs(4, strategy).tolist() == expected


def test_unknown_pairing_is_an_error():
    with pytest.raises(ValueError, match="unknown pairing"):
        make_pairs(4, "random")


TRUE = {
    "wheel_radius_left": 0.0748,
    "wheel_radius_right": 0.0753,
    "wheel_separation": 0.3915,
    "laser_x": 0.1432,
    "laser_y": 0.0085,
    "laser_yaw": -0.0122,
    "time_offset": 0.0,
}
INITIAL = dict(REFERENCE["differential"]["initial"])  # the simulator's differential robot
BOUNDS = {
    "wheel_radius_left": 0.005,
    "wheel_radius_right": 0.005,
    "wheel_separation": 0.03,
    "laser_x": 0.03,
    "laser_y": 0.03,
    "laser_yaw": 0.05,
    "time_offset": 0.0,
}


def synthetic_cost(noise: float, outliers: int = 0) -> PairCost:
    """Noise-free-ish laser motions made from the true odometry of a wiggly drive."""
    rng = np.random.default_rng(3)
    t = np.arange(0, 120, 0.04)
    left = np.cumsum(np.full(t.size, 0.12) + 0.08 * np.sin(t / 5))
    right = np.cumsum(np.full(t.size, 0.12) - 0.08 * np.sin(t / 5 + 1))
    odo = Odometry(get_model("differential"), t, np.column_stack((left, right)))
    key_times = np.arange(0.5, 119, 2.0)
    robot = odo.poses_at(key_times, TRUE)
    x = np.array([TRUE["laser_x"], TRUE["laser_y"], TRUE["laser_yaw"]])
    pairs = make_pairs(len(key_times))
    motion = conjugate(inverse(x), relative(robot[pairs[:, 0]], robot[pairs[:, 1]]))
    motion = motion + rng.normal(0, noise, motion.shape) * [1, 1, 0.3]
    motion[:outliers, :2] += 0.05
    return PairCost(odo, key_times, pairs, motion)


@pytest.mark.parametrize("local_start", [True, False])
def test_optimiser_finds_the_known_minimum_without_noise(local_start):
    cost = synthetic_cost(noise=0.0)
    box = Box.from_spec(INITIAL, BOUNDS)
    settings = SolveSettings(direct_evaluations=1500, local_start=local_start)
    optimiser = Optimiser(cost, box, settings)
    solution = optimiser.run()
    got = box.params(solution.x)
    for name in box.names:
        assert got[name] == pytest.approx(TRUE[name], abs=2e-6), name
    # From the box centre the local solve is sound: DIRECT is not needed.
    assert optimiser.used_direct is not local_start
    assert (solution.evaluations > 1500) is not local_start
    # Every evaluation is counted once and recorded in the best-so-far history.
    history = np.asarray(solution.history)
    assert solution.evaluations == len(history) and np.all(np.diff(history) <= 0)
    assert history[-1] < 1e-12 < history[0]


def test_optimiser_falls_back_to_direct_when_the_local_start_is_poor():
    cost = synthetic_cost(noise=0.0005)
    # The true separation lies at the edge of this box: the local start ends there.
    bounds = {**BOUNDS, "wheel_separation": INITIAL["wheel_separation"] - TRUE["wheel_separation"]}
    box = Box.from_spec(INITIAL, bounds)
    optimiser = Optimiser(cost, box, SolveSettings(direct_evaluations=300))
    solution = optimiser.run()
    assert optimiser.used_direct and solution.evaluations > 300
    got = box.params(solution.x)
    assert got["laser_x"] == pytest.approx(TRUE["laser_x"], abs=1e-3)


def test_chi2_quantile_matches_scipy():
    from scipy.stats import chi2

    for dof in (1, 2, 3, 4, 7):
        for p in (0.5, 0.9, 0.999):
            assert chi2_quantile(p, dof) == pytest.approx(chi2.ppf(p, dof), rel=1e-9)


def test_direct_stops_at_its_budget():
    settings = SolveSettings(direct_evaluations=400)
    optimiser = Optimiser(synthetic_cost(noise=0.0), Box.from_spec(INITIAL, BOUNDS), settings)
    optimiser.direct()
    assert optimiser.evaluations == 400


def test_optimiser_rejects_outliers_and_reports_honest_uncertainty():
    cost = synthetic_cost(noise=0.001, outliers=3)
    box = Box.from_spec(INITIAL, BOUNDS)
    solution = Optimiser(cost, box).run()
    assert not solution.inliers[:3].any()
    unc = assess(solution, box)
    got = box.params(solution.x)
    for name in box.names:
        assert abs(got[name] - TRUE[name]) < 4 * unc.std[name], name
    assert unc.observable and not unc.at_edge


def test_box_maps_the_unit_cube_onto_the_bounds():
    box = Box.from_spec(INITIAL, BOUNDS)
    assert "time_offset" not in box.names
    hi = box.params(np.ones(len(box.names)))
    assert hi["wheel_separation"] == pytest.approx(0.43)
    assert hi["time_offset"] == 0.0


def _matrix(x: float, y: float, th: float) -> np.ndarray:
    c, s = np.cos(th), np.sin(th)
    return np.array([[c, -s, x], [s, c, y], [0.0, 0.0, 1.0]])


def independent_cost() -> PairCost:
    """Laser motions of the same drive computed apart from the cost's code: the exact arc of
    each joint step (constant wheel rates), chained as 3x3 matrices, the laser at R @ X."""
    t = np.arange(0, 60, 0.04)
    left = np.cumsum(np.full(t.size, 0.12) + 0.08 * np.sin(t / 5))
    right = np.cumsum(np.full(t.size, 0.12) - 0.08 * np.sin(t / 5 + 1))
    odo = Odometry(get_model("differential"), t, np.column_stack((left, right)))
    dl = TRUE["wheel_radius_left"] * np.diff(left)
    dr = TRUE["wheel_radius_right"] * np.diff(right)
    robot = [np.eye(3)]
    for ds, dth in zip(0.5 * (dl + dr), (dr - dl) / TRUE["wheel_separation"], strict=True):
        step = _matrix(ds * np.sin(dth) / dth, ds * (1 - np.cos(dth)) / dth, dth)
        robot.append(robot[-1] @ step)
    keys = np.arange(12, t.size - 1, 50)  # key instants on joint samples
    x = _matrix(TRUE["laser_x"], TRUE["laser_y"], TRUE["laser_yaw"])
    laser = [robot[k] @ x for k in keys]
    pairs = make_pairs(len(keys))
    motion = []
    for i, j in pairs:
        m = np.linalg.inv(laser[i]) @ laser[j]
        motion.append((m[0, 2], m[1, 2], np.arctan2(m[1, 0], m[0, 0])))
    return PairCost(odo, t[keys], pairs, np.array(motion))


def test_cost_is_zero_at_truth_against_independent_laser_motions():
    """At the truth only the model's step approximation is left (chord taken as the arc
    length: about 1e-5 m a pair here); a wrong conjugation, sign or frame in the cost
    leaves decimetres (X^-1 T X instead of X T X^-1: 0.29 m)."""
    cost = independent_cost()
    err = cost.pair_errors(TRUE)
    assert np.abs(err[:, :2]).max() < 3e-5 and np.abs(err[:, 2]).max() < 1e-9
    assert cost.position_cost(INITIAL) > 1e-4
    wrong_yaw = dict(TRUE, laser_yaw=TRUE["laser_yaw"] + 0.01)
    assert np.abs(cost.pair_errors(wrong_yaw)[:, :2]).max() > 1e-4


def test_spread_takes_runs_evenly_from_first_to_last():
    picked = spread(566, 200, 5)
    assert len(picked) == 200 and picked[0] == 0 and picked[-1] == 565
    runs = np.split(picked, np.flatnonzero(np.diff(picked) > 1) + 1)
    assert [len(r) for r in runs] == [5] * 40  # runs of consecutive items, none merged
    starts = np.array([r[0] for r in runs])
    assert np.ptp(np.diff(starts)) <= 1  # evenly spaced
    assert np.array_equal(spread(150, 200, 5), np.arange(150))  # fewer: all of them
    assert np.array_equal(spread(566, 0, 5), np.arange(566))  # 0: all of them
    assert np.array_equal(spread(10, 4), [0, 3, 6, 9])  # single items
    assert np.array_equal(spread(10, 3, 5), [0, 1, 2])  # a run no longer than asked
