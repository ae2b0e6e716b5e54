"""The point-to-line polish's correspondence distance: fixed at ``line_max_distance``, or
grown with the residuals' spread (``line_max_sigmas``) up to ``line_max_reach``; the quality
check answered from the polish's wider neighbours as the tree alone answers it."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from calib.matching import MatchSettings, PairMatcher
from contract.se2 import relative
from drivers.sim.world import make_world
from tests.still_scans import still_scan

SCALED = MatchSettings()  # the default: 7 robust sigmas


def _pair(noise: float, seed: int = 3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Two scans 0.5 m apart in a simulated room with ``noise`` (m) on every range, and the
    true motion from the first to the second."""
    rng = np.random.default_rng(seed)
    xy = np.array([[0.0, 0.0], [0.5, 0.1]])
    poses = np.column_stack((xy, [0.0, 0.1]))
    world = make_world(np.array([[-1.5, -1.5], [2.0, 1.5]]), rng)
    scans = [still_scan(pose, world, noise, rng) for pose in poses]
    return scans[0], scans[1], relative(poses[0], poses[1])


def _reach(settings: MatchSettings, noise: float) -> float:
    """The correspondence distance the polish ended with on a pair with ``noise``."""
    target, source, truth = _pair(noise)
    matcher = PairMatcher(settings)
    _, _, asked = matcher._point_to_line(matcher.target(target), source, truth)
    return asked.nearest.bound


def test_the_correspondence_distance_grows_with_the_residuals_spread():
    s = SCALED
    noisy = _reach(s, 0.02)
    assert s.line_max_distance < noisy <= s.line_max_reach
    assert noisy > 0.08  # 7 robust sigmas of the residuals at 20 mm range noise
    assert _reach(s, 0.002) == s.line_max_distance  # 7 sigmas at 2 mm noise: under the floor
    assert _reach(replace(s, line_max_reach=0.08), 0.02) == pytest.approx(0.08)
    assert _reach(replace(s, line_max_sigmas=0.0), 0.02) == s.line_max_distance


def test_a_wider_reach_still_finds_the_true_motion():
    target, source, truth = _pair(0.02)
    start = truth + np.array([0.01, -0.01, 0.004])
    m = PairMatcher(SCALED).polish(PairMatcher(SCALED).target(target), source, start)
    assert m.ok
    assert np.hypot(*(m.pose[:2] - truth[:2])) < 0.005
    assert abs(m.pose[2] - truth[2]) < 0.003


def test_the_quality_check_from_wider_neighbours_is_the_trees(monkeypatch):
    """With the reach grown past the inlier distance the polish's neighbours still answer
    the quality check, and say what the tree alone says."""
    matcher = PairMatcher(SCALED)
    answered = []
    quality = PairMatcher.quality

    def spy(self, target, source, pose, asked=None):
        answered.append(asked is not None and asked.nearest.bound > self.settings.inlier_distance
                        and asked.fits(self.settings.inlier_distance, len(source)))
        return quality(self, target, source, pose, asked)

    monkeypatch.setattr(PairMatcher, "quality", spy)
    for seed in range(3):
        target, source, truth = _pair(0.02, seed)
        m = matcher.polish(matcher.target(target), source, truth)
        alone = quality(matcher, matcher.target(target), source, m.pose)
        assert np.isclose(m.overlap, alone[0], rtol=0, atol=1e-15)
        assert np.isclose(m.rmse, alone[1], rtol=1e-12)
    assert answered and all(answered)
