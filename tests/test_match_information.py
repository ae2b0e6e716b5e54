"""A scan match's information about its pose (``Match.information``) and the cost's per-pair
whitening from it (``PairCost.weigh``, ``MatchSettings.weigh_matches``)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from calib.cost import PairCost
from calib.matching import MatchSettings, PairMatcher, scan_points
from calib.solve import Box, Optimiser
from contract.se2 import compose, inverse
from drivers.sim.world import raycast
from tests.test_pairs_solve import BOUNDS, INITIAL, TRUE, synthetic_cost

ANGLES = np.linspace(-np.pi, np.pi, 1440, endpoint=False)
WEIGH = MatchSettings(weigh_matches=True)


def _scan(pose: np.ndarray, world: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    r = raycast(np.repeat(pose[None, :2], len(ANGLES), 0), pose[2] + ANGLES, world, 5.0)
    return scan_points(r + rng.normal(0.0, 0.01, len(r)), ANGLES)


def test_a_corridor_match_knows_little_along_the_corridor_and_much_across_it():
    # Two long walls 2 m apart along x, cut at 5 m by the range: nothing pins x down.
    world = np.array([[-50.0, -1.0, 50.0, -1.0], [-50.0, 1.0, 50.0, 1.0]])
    rng = np.random.default_rng(3)
    a, b = np.array([0.0, 0.0, 0.0]), np.array([0.3, 0.05, 0.02])
    truth = compose(inverse(a), b)
    match = PairMatcher(WEIGH).match(_scan(a, world, rng), _scan(b, world, rng), truth)
    info = match.information
    assert match.ok and info is not None
    assert np.allclose(info, info.T) and np.all(np.linalg.eigvalsh(info) > 0)
    cov = np.linalg.inv(info)
    assert np.sqrt(cov[1, 1]) < 1e-3  # across: sub-millimetre
    # Along: loose. The normals' own noise still lends it some stiffness (smoothed, 6x
    # across's sigma here; from the raw normals, 4x), where its errors spread 50x.
    assert np.sqrt(cov[0, 0]) > 5 * np.sqrt(cov[1, 1])


def test_without_weighing_no_information_is_computed():
    world = np.array([[-3.0, -2.0, 3.0, -2.0], [3.0, -2.0, 3.0, 2.0],
                      [3.0, 2.0, -3.0, 2.0], [-3.0, 2.0, -3.0, -2.0]])
    rng = np.random.default_rng(5)
    scan = _scan(np.zeros(3), world, rng)
    off = MatchSettings(weigh_matches=False)
    assert PairMatcher(off).match(scan, scan, np.zeros(3)).information is None
    assert PairMatcher().match(scan, scan, np.zeros(3)).information is not None  # the default


def test_a_room_match_knows_every_direction_about_as_well_as_its_errors_say():
    # A closed 6 x 4 m room: well constrained; the stated sigma near the errors' spread.
    world = np.array([[-3.0, -2.0, 3.0, -2.0], [3.0, -2.0, 3.0, 2.0],
                      [3.0, 2.0, -3.0, 2.0], [-3.0, 2.0, -3.0, -2.0], [1.0, 0.5, 1.5, 1.2]])
    rng = np.random.default_rng(4)
    a, b = np.array([0.0, 0.0, 0.0]), np.array([0.3, 0.1, 0.05])
    truth = compose(inverse(a), b)
    errors, sigmas = [], []
    for _ in range(40):
        m = PairMatcher(WEIGH).match(_scan(a, world, rng), _scan(b, world, rng), truth)
        errors.append(m.pose - truth)
        sigmas.append(np.sqrt(np.diag(np.linalg.inv(m.information))))
    spread, stated = np.std(errors, axis=0), np.median(sigmas, axis=0)
    assert np.all(stated > 0.3 * spread) and np.all(stated < 3.0 * spread)


def test_a_match_covariance_is_carried_into_the_robot_frame():
    loose = np.diag([1.0 / 0.05**2, 1e12, 1e12])  # the laser's x known to 5 cm only
    cost = PairCost(odometry=None, key_times=np.zeros(2),  # type: ignore[arg-type]
                    pairs=np.array([[0, 1]]), laser_motion=np.array([[0.3, 0.0, 0.1]]),
                    match_information=loose[None])
    yaw = 0.3
    cov = cost._match_covariance(np.array([0.2, -0.1, yaw]))[0]
    along = np.array([np.cos(yaw), np.sin(yaw), 0.0])  # the laser's x axis, robot frame
    across = np.array([-np.sin(yaw), np.cos(yaw), 0.0])
    assert along @ cov @ along == pytest.approx(0.05**2, rel=1e-3)
    assert across @ cov @ across < 1e-9


def test_without_match_information_weigh_changes_nothing():
    cost = PairCost(odometry=None, key_times=np.zeros(2),  # type: ignore[arg-type]
                    pairs=np.array([[0, 1]]), laser_motion=np.zeros((1, 3)))
    cost.weigh({"laser_x": 0.0, "laser_y": 0.0, "laser_yaw": 0.0})
    assert cost._whitening is None


LOOSE = 0.004  # m: every other match's sigma along the laser's x (the others' 0.5 mm)


def _drive_cost(weigh: bool) -> tuple[PairCost, dict[str, float]]:
    """test_pairs_solve's wiggly differential drive, its matches exact but for every other
    one, which is 3 mm off along the laser's x: a direction its information (sigma LOOSE)
    says it knows loosely, when ``weigh``; the others' say 0.5 mm."""
    exact = synthetic_cost(noise=0.0)
    motion = exact.laser_motion.copy()
    motion[::2, 0] += 0.003
    sigma = np.tile([0.0005, 0.0005, 0.0002], (len(motion), 1))
    sigma[::2, 0] = LOOSE
    info = np.stack([np.diag(1.0 / s**2) for s in sigma]) if weigh else None
    return replace(exact, laser_motion=motion, match_information=info), dict(TRUE)


def test_a_match_off_where_it_knows_little_drags_the_fit_little():
    box = Box.from_spec(INITIAL, BOUNDS)
    errors = {}
    for weigh in (False, True):
        cost, true = _drive_cost(weigh)
        got = box.params(Optimiser(cost, box).run().x)
        errors[weigh] = np.array([abs(got[n] - true[n]) for n in box.names])
    # The wheels and laser_x (indices 0-3), which the offsets pull on when every pair
    # counts alike: a tenth of that pull or less.
    assert np.all(errors[False][:4] > 1e-6)
    assert np.all(errors[True][:4] < 0.1 * errors[False][:4])


def test_weigh_adds_the_pair_noise_that_the_matches_do_not_explain():
    cost, true = _drive_cost(weigh=True)
    rng = np.random.default_rng(8)
    motion = cost.laser_motion
    motion[::2, 0] += rng.normal(0.0, LOOSE, len(motion[::2])) - 0.003  # as stated
    motion += rng.normal(0.0, 1.0, motion.shape) * [0.002, 0.002, 0.0005]  # and the rest
    cost.weigh(true)
    r = cost.residuals(true)
    # Whitened by each match's covariance plus the rest estimated: about unit variance,
    # the good and the loose pairs alike.
    for part in (r[::2], r[1::2]):
        assert np.std(part[:, :2]) == pytest.approx(1.0, abs=0.3)
        assert np.std(part[:, 2]) == pytest.approx(1.0, abs=0.3)
