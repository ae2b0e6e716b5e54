"""The point-to-line polish on a truncated view (240 deg, 5.6 m): line ends left out, symmetric
normals; unbiased along the motion where the old polish landed short (issue 22)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from calib.matching import MatchSettings, PairMatcher, inner_points, scan_points
from contract.se2 import relative
from drivers.sim.world import make_world
from tests.still_scans import still_scan


def _views(count: int) -> tuple[np.ndarray, list[np.ndarray]]:
    """Laser poses along a spiral-ish loop in a simulated room, and their noise-free scans."""
    rng = np.random.default_rng(7)
    s = np.linspace(0.0, 4 * np.pi, count)
    radius = 1.0 + 0.25 * s / np.pi
    xy = np.column_stack((radius * np.cos(s), radius * np.sin(s)))
    heading = np.arctan2(np.gradient(xy[:, 1]), np.gradient(xy[:, 0]))
    poses = np.column_stack((xy, heading))
    world = make_world(xy, rng)
    return poses, [still_scan(pose, world) for pose in poses]


@pytest.fixture(scope="module")
def views() -> tuple[np.ndarray, list[np.ndarray]]:
    return _views(160)


def _along_errors(views, settings: MatchSettings) -> np.ndarray:
    """Per pair about 0.5 m apart: polished (from the true motion) minus true, along it (m)."""
    poses, scans = views
    matcher = PairMatcher(settings)
    step = np.hypot(*np.diff(poses[:, :2], axis=0).T).mean()
    gap = max(1, round(0.5 / step))
    out = []
    for i in range(0, len(poses) - gap, 1):
        truth = relative(poses[i], poses[i + gap])
        pose = matcher.point_to_line(scans[i], scans[i + gap], truth)
        u = truth[:2] / np.linalg.norm(truth[:2])
        out.append((pose[:2] - truth[:2]) @ u)
    return np.array(out)


def _trimmed_mean(x: np.ndarray) -> float:
    lo, hi = np.percentile(x, [10, 90])
    return float(x[(x >= lo) & (x <= hi)].mean())


def test_polish_is_unbiased_along_the_motion_on_a_truncated_view(views):
    old = replace(MatchSettings(), line_end_beams=0, line_symmetric=False)
    before = _trimmed_mean(_along_errors(views, old))
    after = _trimmed_mean(_along_errors(views, MatchSettings()))
    print(f"along the motion: old {before * 1e6:+.1f} um, new {after * 1e6:+.1f} um")
    assert before < -1.5e-5  # the old polish lands short, noise-free (this view shows it)
    assert abs(after) < 0.2 * abs(before)


def test_inner_points_leave_out_line_ends():
    r = np.full(40, 3.0)
    r[10:13] = np.inf  # a gap of missing beams
    r[25:] = 4.0  # a jump in range between beams 24 and 25
    angles = np.linspace(-0.5, 0.5, 40)
    inner = inner_points(scan_points(r, angles), 2)
    valid = np.flatnonzero(np.isfinite(r))
    ends = {0, 1, 8, 9, 13, 14, 23, 24, 25, 26, 38, 39}
    assert [int(k) for k in valid[~inner]] == sorted(ends)
    assert inner_points(scan_points(r, angles), 0).all()


def test_inner_points_of_unordered_points_leave_nothing_out():
    rng = np.random.default_rng(1)
    points = rng.uniform(-3.0, 3.0, (200, 2))
    assert inner_points(points, 2).all()


def test_the_polish_answers_for_its_points_in_the_quality_check(views, monkeypatch):
    """quality() with the polish's neighbours (every point away from line ends: the
    candidates; the rest: the tree) says what the tree alone says, and is what a match
    reports."""
    poses, scans = views
    matcher = PairMatcher(MatchSettings())
    asked_at = []
    quality = PairMatcher.quality

    def spy(self, target, source, pose, asked=None):
        asked_at.append(asked is not None and asked.fits(self.settings.inlier_distance,
                                                         len(source)))
        return quality(self, target, source, pose, asked)

    monkeypatch.setattr(PairMatcher, "quality", spy)
    for i in range(0, 120, 10):
        target, source = scans[i], scans[i + 8]
        start = relative(poses[i], poses[i + 8]) + np.array([0.01, -0.01, 0.005])
        m = matcher.polish(matcher.target(target), source, start)
        alone = quality(matcher, matcher.target(target), source, m.pose)
        assert np.isclose(m.overlap, alone[0], rtol=0, atol=1e-15)
        assert np.isclose(m.rmse, alone[1], rtol=1e-12)
    assert asked_at and all(asked_at)
    # Points near line ends were left to the tree: both ways were taken.
    assert not all(inner_points(s, 2).all() for s in scans[:128])
