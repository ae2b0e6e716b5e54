"""Key instants by travelled distance and rotation; pairing strategies."""

from __future__ import annotations

import numpy as np

from contract.choices import PAIRINGS

# Less travel (m) and rotation (rad) than these is the robot standing still (encoders at
# rest; a start from rest moves about 1 mm in its first 0.1 s).
STILL_TRAVEL = 1e-4
STILL_ROTATION = 1e-4


def standstill_edges(still: np.ndarray) -> np.ndarray:
    """Indices of the candidates at rest next to motion (``still``: at rest, per
    candidate): the last one before the robot moves off, the first one after it stops."""
    still = np.asarray(still, dtype=bool)
    starts = np.flatnonzero(still[:-1] & ~still[1:])
    stops = np.flatnonzero(~still[:-1] & still[1:]) + 1
    return np.union1d(starts, stops)


def key_instants(
    travel: np.ndarray,
    rotation: np.ndarray,
    segment_length: float,
    segment_angle: float,
    still: np.ndarray | None = None,
) -> np.ndarray:
    """Indices of candidate instants where the motion since the last key instant first
    reaches ``segment_length`` metres or ``segment_angle`` radians; the first is index 0.
    Given ``still`` (at rest, per candidate), also where the robot moves off from rest and
    where it comes to rest (:func:`standstill_edges`), one key a standstill: its last
    instant at rest, and no pair wholly at rest.

    The keys at rest are the clock offset's information: a pair from rest to speed sees
    the odometry's whole change of speed, where a pair at a steady speed, or one that
    spans a stop, has the same speed at both ends and says next to nothing about it
    (bench/time_offset.py). ``travel`` and ``rotation`` are cumulative (non-decreasing) at
    each candidate.
    """
    n = len(travel)
    edges = standstill_edges(still) if still is not None else np.zeros(0, dtype=int)
    keys = [0]
    last = 0
    while True:
        d_next = np.searchsorted(travel, travel[last] + segment_length, side="left")
        r_next = np.searchsorted(rotation, rotation[last] + segment_angle, side="left")
        nxt = int(min(d_next, r_next))
        later = edges[np.searchsorted(edges, last, side="right"):]
        at_edge = bool(later.size) and later[0] <= nxt
        if at_edge:
            nxt = int(later[0])
        if nxt >= n:
            return np.asarray(keys, dtype=int)
        nxt = max(nxt, last + 1)
        if at_edge and (travel[nxt] - travel[last] <= STILL_TRAVEL
                        and rotation[nxt] - rotation[last] <= STILL_ROTATION):
            keys[-1] = nxt  # at rest since the last key: the later instant instead
        else:
            keys.append(nxt)
        last = nxt


def split_at_gaps(times: np.ndarray, factor: float = 5.0) -> np.ndarray:
    """Segment number (0, 1, ...) of each sample of a stream: a new segment begins after
    any interval longer than ``factor`` times the stream's median interval."""
    times = np.asarray(times, dtype=float)
    if len(times) < 3:
        return np.zeros(len(times), dtype=int)
    dt = np.diff(times)
    positive = dt[dt > 0]
    median = float(np.median(positive)) if positive.size else 0.0
    if median <= 0.0:
        return np.zeros(len(times), dtype=int)
    return np.concatenate(([0], np.cumsum(dt > factor * median))).astype(int)


def spread(count: int, at_most: int, run: int = 1) -> np.ndarray:
    """Indices of at most ``at_most`` of ``count`` items in runs of ``run`` consecutive
    ones, the runs evenly spread from the first item to the last (all of them when
    ``at_most`` is 0 or no fewer than ``count``). Consecutive pairs share key scans: a run
    of them prepares one scan a pair for matching, where single pairs prepare two."""
    if at_most <= 0 or count <= at_most:
        return np.arange(count)
    run = max(1, min(run, at_most))
    starts = np.linspace(0, count - run, at_most // run).round().astype(int)
    return np.unique((starts[:, None] + np.arange(run)).ravel())


def make_pairs(
    n_keys: int, pairing: str = "consecutive", groups: np.ndarray | None = None
) -> np.ndarray:
    """Pairs (P, 2) of key-instant indices i < j.

    - ``consecutive``: (j-1, j): short, independent segments.
    - ``first``: (0, j), the reference's choice: long, correlated segments.
    - ``mixed``: consecutive plus spans of 2 and 4 key instants.

    ``groups`` (one per key instant): pairs only within a group (no pair across a gap
    in the log); ``first`` then pairs each group's first key instant with its later ones.
    """
    if groups is not None:
        groups = np.asarray(groups)
        if pairing == "first":
            first = np.searchsorted(groups, groups, side="left")  # groups are sorted
            j = np.flatnonzero(first != np.arange(n_keys))
            return np.column_stack((first[j], j)).astype(int)
        pairs = make_pairs(n_keys, pairing)
        return pairs[groups[pairs[:, 0]] == groups[pairs[:, 1]]]
    if n_keys < 2:
        return np.zeros((0, 2), dtype=int)
    j = np.arange(1, n_keys)
    if pairing == "consecutive":
        return np.column_stack((j - 1, j))
    if pairing == "first":
        return np.column_stack((np.zeros_like(j), j))
    if pairing == "mixed":
        spans = [
            np.column_stack((np.arange(0, n_keys - s), np.arange(s, n_keys))) for s in (1, 2, 4)
        ]
        return np.vstack([p for p in spans if len(p)])
    raise ValueError(f"unknown pairing strategy {pairing!r}; known: {list(PAIRINGS)}")
