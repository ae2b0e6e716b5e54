"""Driver-to-disk latency figures of the recorder's status: percentiles of the recent
samples, and a cumulative histogram a client can difference between two snapshots."""

from __future__ import annotations

import math
from collections import deque

import numpy as np

# Upper edges (ms) of the driver-to-disk latency histogram in ``stats()``: cumulative counts
# since start, so that a client differencing two snapshots gets any interval's percentiles
# (the reservoir's p50/p99 mix everything since start).
LATENCY_EDGES_MS: tuple[int, ...] = (
    *range(5, 200, 5), 200, 250, 300, 400, 500, 750, 1000, 2000, 5000, 10000,
)
LATENCY_EDGES_NS = [e * 1_000_000 for e in LATENCY_EDGES_MS]


def latency_summary(values_ms: np.ndarray) -> dict[str, float | None]:
    """The median, 99th percentile and maximum of latencies in ms (None: no samples)."""
    if len(values_ms) == 0:
        return {"p50": None, "p99": None, "max": None}
    p50, p99 = np.percentile(values_ms, [50, 99])
    return {"p50": float(p50), "p99": float(p99), "max": float(np.max(values_ms))}


def latency_percentiles(samples: deque[int]) -> dict[str, float | int | None]:
    """``latency_summary`` of latencies in ns, with their count."""
    values = np.fromiter(samples, dtype=np.int64, count=len(samples)) / 1e6
    return {"n": len(values), **latency_summary(values)}


def latency_histogram(counts: list[int]) -> dict[str, int]:
    """The non-empty buckets as ``{upper edge ms: count}`` (``"inf"``: beyond the last)."""
    edges = [str(e) for e in LATENCY_EDGES_MS] + ["inf"]
    return {edge: n for edge, n in zip(edges, counts, strict=True) if n}


def histogram_percentile(hist: dict[str, int], q: float) -> float | None:
    """The upper edge (ms) of the bucket holding the ``q`` quantile (0..1) of ``hist``.

    ``hist`` is a ``latency_hist_ms`` or the difference of two: an upper bound, to the
    bucket's width, of that percentile; None when empty; inf when beyond the last edge.
    """
    buckets = sorted((math.inf if k == "inf" else float(k), n) for k, n in hist.items() if n)
    total = sum(n for _, n in buckets)
    if total == 0:
        return None
    rank, seen = q * total, 0
    for edge, n in buckets:
        seen += n
        if seen >= rank:
            return edge
    return buckets[-1][0]
