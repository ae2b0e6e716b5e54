"""Exact nearest neighbours of points that move a little from one query to the next.

The point-to-line polish asks, every iteration, for each source point's nearest target
point within a bound, while the pose moves by millimetres. Asking the k-d tree each time
was half the polish's cost. Here the tree gives each point a few candidates once, within
the bound plus a margin. Later queries pick the nearest candidate. The answer is the
tree's whenever no unlisted target point can be nearer. That holds where the best
candidate is closer than the last candidate's distance, less how far the point has moved
since. The few points where it does not hold ask the tree again, and every point does
once any of them has moved by half the margin.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

FAR = 1e9  # where a missing candidate lies: never the nearest, its squared distance finite


class MovingNearest:
    """``query(moved)`` answers as ``tree.query(moved, distance_upper_bound=bound)`` does:
    distances (inf where nothing lies within ``bound``) and indices (``len(points)`` there).
    """

    def __init__(
        self, tree: cKDTree, bound: float, candidates: int = 4, margin: float = 0.02
    ) -> None:
        self.tree = tree
        self.bound = bound
        self.candidates = candidates
        self.margin = margin
        self._padded = np.vstack((tree.data, [[FAR, FAR]]))
        self._anchor: np.ndarray | None = None
        self._cand = np.zeros((0, candidates), dtype=np.intp)
        self._cand_x = self._cand_y = np.zeros((0, candidates))  # the candidates' coordinates
        self._reach = np.zeros(0)

    def _ask_tree(self, moved: np.ndarray) -> None:
        d, idx = self.tree.query(
            moved, k=self.candidates, distance_upper_bound=self.bound + self.margin
        )
        self._anchor = moved.copy()
        self._cand = idx.reshape(len(moved), self.candidates)
        self._cand_x = self._padded[:, 0][self._cand]
        self._cand_y = self._padded[:, 1][self._cand]
        # Every target point not listed lies at least this far from the anchor.
        self._reach = np.minimum(d.reshape(len(moved), self.candidates)[:, -1],
                                 self.bound + self.margin)

    def asked(self, n_points: int) -> bool:
        """Whether the tree has been asked about ``n_points`` points (later queries of as
        many points take its candidates)."""
        return self._anchor is not None and len(self._anchor) == n_points

    def query(self, moved: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Nearest target point of each row of ``moved`` (N, 2) within the bound."""
        if self._anchor is None or len(self._anchor) != len(moved):
            self._ask_tree(moved)
        delta = moved - self._anchor
        shift = np.hypot(delta[:, 0], delta[:, 1])
        if shift.max(initial=0.0) > self.margin / 2:
            self._ask_tree(moved)
            shift = np.zeros(len(moved))
        gap_x = self._cand_x - moved[:, :1]
        gap_y = self._cand_y - moved[:, 1:]
        d2 = gap_x * gap_x + gap_y * gap_y
        best = d2.argmin(axis=1)[:, None]
        d = np.sqrt(np.take_along_axis(d2, best, axis=1)[:, 0])
        idx = np.take_along_axis(self._cand, best, axis=1)[:, 0]
        # Unlisted points lie at least ``sure`` away: farther than the best candidate, or
        # (where no candidate is within the bound) beyond the bound.
        sure = self._reach - shift
        unsure = (d > sure) & (sure < self.bound)
        if unsure.any():
            d[unsure], idx[unsure] = self.tree.query(
                moved[unsure], distance_upper_bound=self.bound
            )
        outside = ~(d < self.bound)
        d[outside] = np.inf
        idx[outside] = self.tree.n
        return d, idx


__all__ = ["MovingNearest"]
