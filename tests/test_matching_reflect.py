"""The reflected polish (``MatchSettings.line_reflect``): a polish that keeps a share of its
start's offset, polished again from the start reflected through its result and averaged,
keeps the square of that share; a second polish in another basin, or one that fails its
checks, leaves the first as it was."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from calib.matching import Match, MatchSettings, PairMatcher

SOURCE = np.array([[2.0, 0.0], [0.0, 3.0], [-1.0, -1.0]])  # reach 3 m
TRUTH = np.array([0.5, 0.1, np.pi - 0.002])  # a heading near the wrap
SHARE = 0.2


def _keeping(share: float, fail_ahead: bool = False):
    """A polish that ends at TRUTH plus ``share`` of its start's offset from TRUTH (and,
    with ``fail_ahead``, fails its checks from any start ahead of TRUTH in x)."""

    def polish(self, target, source, start):
        offset = np.asarray(start, float) - TRUTH
        offset[2] = np.angle(np.exp(1j * offset[2]))
        pose = TRUTH + share * offset
        pose[2] = np.angle(np.exp(1j * pose[2]))
        ok = not (fail_ahead and offset[0] > 0)
        return Match(pose, 0.9, 0.01, ok, information=np.eye(3))

    return polish


def _reflected(monkeypatch, settings: MatchSettings, start: np.ndarray, polish) -> Match:
    monkeypatch.setattr(PairMatcher, "polish", polish)
    matcher = PairMatcher(settings)
    return matcher._reflected(None, SOURCE, start, matcher.polish(None, SOURCE, start))


def _error(pose: np.ndarray) -> np.ndarray:
    e = np.asarray(pose, float) - TRUTH
    e[2] = np.angle(np.exp(1j * e[2]))
    return e


def test_the_reflected_polish_keeps_the_square_of_the_share(monkeypatch):
    start = TRUTH + np.array([-0.004, 0.002, -0.03])  # reflected, the heading crosses pi
    m = _reflected(monkeypatch, MatchSettings(), start, _keeping(SHARE))
    assert m.ok and m.overlap == 0.9 and np.array_equal(m.information, np.eye(3))
    assert _error(m.pose) == pytest.approx(SHARE**2 * _error(start), abs=1e-12)
    off = _reflected(monkeypatch, replace(MatchSettings(), line_reflect=False), start,
                     _keeping(SHARE))
    assert _error(off.pose) == pytest.approx(SHARE * _error(start), abs=1e-12)


def test_a_second_polish_that_fails_leaves_the_first(monkeypatch):
    start = TRUTH + np.array([-0.004, 0.0, 0.0])  # reflected: 2.4 mm ahead, where it fails
    m = _reflected(monkeypatch, MatchSettings(), start, _keeping(SHARE, fail_ahead=True))
    assert m.ok
    assert np.allclose(m.pose, TRUTH + SHARE * (start - TRUTH))


def test_a_second_polish_in_another_basin_leaves_the_first(monkeypatch):
    """A featureless view: the reflected start falls into a minimum 5 cm away."""
    keep = _keeping(SHARE)

    def two_basins(self, target, source, start):
        m = keep(self, target, source, start)
        if np.asarray(start, float)[0] > TRUTH[0]:
            return replace(m, pose=m.pose + np.array([0.05, 0.0, 0.0]))
        return m

    start = TRUTH + np.array([-0.004, 0.0, 0.0])
    m = _reflected(monkeypatch, MatchSettings(), start, two_basins)
    assert np.allclose(m.pose, TRUTH + SHARE * (start - TRUTH))


def test_a_polish_that_failed_is_not_reflected(monkeypatch):
    calls = []
    keep = _keeping(SHARE)

    def counted(self, target, source, start):
        calls.append(start)
        return replace(keep(self, target, source, start), ok=False)

    m = _reflected(monkeypatch, MatchSettings(), TRUTH + 0.001, counted)
    assert not m.ok and len(calls) == 1
