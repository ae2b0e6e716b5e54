"""Key instants by travelled distance and rotation; pairing strategies."""

from __future__ import annotations

import numpy as np

STRATEGIES = ("consecutive", "first", "mixed")


def key_instants(
    travel: np.ndarray, rotation: np.ndarray, segment_length: float, segment_angle: float
) -> np.ndarray:
    """Indices of candidate instants where the motion since the last key instant first
    reaches ``segment_length`` metres or ``segment_angle`` radians; the first is index 0.

    ``travel`` and ``rotation`` are cumulative (non-decreasing) at each candidate.
    """
    keys = [0]
    last = 0
    n = len(travel)
    while True:
        d_next = np.searchsorted(travel, travel[last] + segment_length, side="left")
        r_next = np.searchsorted(rotation, rotation[last] + segment_angle, side="left")
        nxt = int(min(d_next, r_next))
        if nxt >= n:
            return np.asarray(keys, dtype=int)
        nxt = max(nxt, last + 1)
        keys.append(nxt)
        last = nxt


def make_pairs(n_keys: int, strategy: str = "consecutive") -> np.ndarray:
    """Pairs (P, 2) of key-instant indices i < j.

    - ``consecutive``: (j-1, j): short, independent segments.
    - ``first``: (0, j), the reference's choice: long, correlated segments.
    - ``mixed``: consecutive plus spans of 2 and 4 key instants.
    """
    if n_keys < 2:
        return np.zeros((0, 2), dtype=int)
    j = np.arange(1, n_keys)
    if strategy == "consecutive":
        return np.column_stack((j - 1, j))
    if strategy == "first":
        return np.column_stack((np.zeros_like(j), j))
    if strategy == "mixed":
        spans = [
            np.column_stack((np.arange(0, n_keys - s), np.arange(s, n_keys))) for s in (1, 2, 4)
        ]
        return np.vstack([p for p in spans if len(p)])
    raise ValueError(f"unknown pairing strategy {strategy!r}; known: {list(STRATEGIES)}")
