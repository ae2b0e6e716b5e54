"""calib.nearest.MovingNearest answers exactly as the k-d tree does, however far and in
whatever steps the points move."""

import numpy as np
from scipy.spatial import cKDTree

from calib.nearest import MovingNearest


def _scan_like(rng: np.random.Generator, n: int) -> np.ndarray:
    """Points on a few walls, 1 cm apart and noisy, plus scattered clutter."""
    walls = [np.column_stack((np.linspace(-3, 3, n // 3), np.full(n // 3, y))) for y in (-2, 2)]
    side = np.column_stack((np.full(n // 6, 3.0), np.linspace(-2, 2, n // 6)))
    clutter = rng.uniform(-3, 3, (n // 6, 2))
    return np.vstack((*walls, side, clutter)) + rng.normal(0, 0.01, (n // 3 * 2 + n // 6 * 2, 2))


def test_moving_queries_equal_the_tree_at_every_step() -> None:
    rng = np.random.default_rng(5)
    target = _scan_like(rng, 1200)
    tree = cKDTree(target)
    source = _scan_like(rng, 1200)
    nearest = MovingNearest(tree, bound=0.05)
    moved = source.copy()
    # Steps from 0.1 mm to 2 cm: the small ones keep the candidates, the large ones
    # force the tree to be asked again.
    for step in (1e-4, 5e-4, 2e-3, 2e-3, 8e-3, 2e-2, 1e-4, 0.0):
        moved = moved + rng.normal(0, step, moved.shape)
        d, idx = nearest.query(moved)
        d_tree, idx_tree = tree.query(moved, distance_upper_bound=0.05)
        assert np.array_equal(idx, idx_tree)
        found = np.isfinite(d_tree)
        assert np.array_equal(np.isfinite(d), found)
        assert np.allclose(d[found], d_tree[found], rtol=0, atol=1e-12)
        assert found.any() and not found.all()  # both kinds of answer were exercised


def test_a_point_leaving_its_candidates_is_asked_again() -> None:
    target = np.array([[0.0, 0.0], [0.02, 0.0], [0.04, 0.0], [0.06, 0.0], [1.0, 0.0]])
    tree = cKDTree(target)
    nearest = MovingNearest(tree, bound=0.05, candidates=2, margin=0.5)
    nearest.query(np.array([[0.0, 0.001]]))
    # 5 cm along, within the margin: the nearest is a point that was not a candidate.
    d, idx = nearest.query(np.array([[0.05, 0.001]]))
    d_tree, idx_tree = tree.query([[0.05, 0.001]], distance_upper_bound=0.05)
    assert idx[0] == idx_tree[0] and np.isclose(d[0], d_tree[0])
