"""A 2D world of line segments (room, pillars, clutter) and vectorised ray casting."""

from __future__ import annotations

import numpy as np

from contract.se2 import transform_points


def box_segments(cx: float, cy: float, w: float, h: float, yaw: float = 0.0) -> np.ndarray:
    """The four sides (4, 4) of a w x h rectangle centred at (cx, cy)."""
    corners = np.array([[-w, -h], [w, -h], [w, h], [-w, h]]) * 0.5
    pts = transform_points(np.array([cx, cy, yaw]), corners)
    return np.hstack((pts, np.roll(pts, -1, axis=0)))


def circle_segments(cx: float, cy: float, radius: float, sides: int = 10) -> np.ndarray:
    a = np.linspace(0.0, 2 * np.pi, sides + 1)
    pts = np.column_stack((cx + radius * np.cos(a), cy + radius * np.sin(a)))
    return np.hstack((pts[:-1], pts[1:]))


def make_world(path_xy: np.ndarray, rng: np.random.Generator, margin: float = 2.0) -> np.ndarray:
    """A room around a path with pillars and wall-side clutter kept 0.6 m off the path."""
    lo = path_xy.min(axis=0) - margin
    hi = path_xy.max(axis=0) + margin
    (x0, y0), (x1, y1) = lo, hi
    walls = np.array([[x0, y0, x1, y0], [x1, y0, x1, y1], [x1, y1, x0, y1], [x0, y1, x0, y0]])
    parts = [walls]
    # A doorway-like niche makes the room less symmetric.
    parts.append(box_segments(x1 - 1.0, y1 + 0.5, 1.2, 1.0)[[0, 1, 3]])
    placed = 0
    for _ in range(200):
        if placed >= 12:
            break
        c = rng.uniform(lo + 0.3, hi - 0.3)
        if np.min(np.hypot(*(path_xy - c).T)) < 0.9:
            continue
        if rng.random() < 0.5:
            w, h = rng.uniform(0.2, 0.6, 2)
            parts.append(box_segments(c[0], c[1], w, h, rng.uniform(0, np.pi)))
        else:
            parts.append(circle_segments(c[0], c[1], rng.uniform(0.1, 0.25)))
        placed += 1
    return np.vstack(parts)


def raycast(
    origins: np.ndarray, angles: np.ndarray, segments: np.ndarray, max_range: float
) -> np.ndarray:
    """Distance along each ray (origins (N, 2), angles (N,)) to the nearest segment; inf if
    none within ``max_range``. Exhaustive: every ray against every segment."""
    d = np.column_stack((np.cos(angles), np.sin(angles)))
    p = segments[None, :, :2]
    e = segments[None, :, 2:] - p
    w = p - origins[:, None, :]
    denom = d[:, None, 0] * e[..., 1] - d[:, None, 1] * e[..., 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[..., 0] * e[..., 1] - w[..., 1] * e[..., 0]) / denom
        u = (w[..., 0] * d[:, None, 1] - w[..., 1] * d[:, None, 0]) / denom
    hit = (np.abs(denom) > 1e-12) & (t > 1e-6) & (u >= 0.0) & (u <= 1.0)
    t = np.where(hit, t, np.inf).min(axis=1)
    t[t > max_range] = np.inf
    return t


def raycast_sweep(
    origins: np.ndarray, angles: np.ndarray, segments: np.ndarray, max_range: float
) -> np.ndarray:
    """The same distances as :func:`raycast` for one sweep of a scanner whose rays turn
    steadily (angles increasing, about one turn): each segment is tested only
    against the rays whose bearing falls in the angular span it covers, seen from the
    sweep's first, middle and last origins (plus a ray of margin), which is a superset
    of the rays that can hit it while the scanner moves a little."""
    n = len(angles)
    step = (angles[-1] - angles[0]) / max(n - 1, 1)
    views = origins[[0, n // 2, n - 1]]
    ends = np.concatenate((segments[:, :2], segments[:, 2:]))
    rel = ends[None, :, :] - views[:, None, :]
    bearing = np.arctan2(rel[..., 1], rel[..., 0])  # (3, 2S)
    s_count = len(segments)
    b = np.concatenate((bearing[:, :s_count], bearing[:, s_count:]))  # (6, S)
    # Span of each segment's bearings, relative to the first one, unwrapped.
    rel_b = (b - b[0] + np.pi) % (2 * np.pi) - np.pi
    lo = b[0] + rel_b.min(axis=0)
    hi = b[0] + rel_b.max(axis=0)
    wide = (hi - lo) > np.pi - 0.1
    # Ray indices in unwrapped coordinates; a sweep a little over or under one turn
    # (the robot turns while scanning) aliases a bearing one turn earlier or later.
    turn = 2 * np.pi / step
    start = np.floor(((lo - angles[0]) % (2 * np.pi)) / step) - 1
    span = np.ceil((hi - lo) / step) + 3
    start[wide], span[wide] = 0, n
    starts = np.concatenate([start + k * turn for k in (-1, 0, 1)]).astype(int)
    spans = np.tile(span, 3).astype(int)
    ends = np.minimum(starts + spans, n)
    starts = np.maximum(starts, 0)
    count = np.maximum(ends - starts, 0)
    seg_idx = np.repeat(np.tile(np.arange(s_count), 3), count)
    offsets = np.arange(int(count.sum())) - np.repeat(np.cumsum(count) - count, count)
    ray = np.repeat(starts, count) + offsets
    o = origins[ray]
    d = np.column_stack((np.cos(angles[ray]), np.sin(angles[ray])))
    p = segments[seg_idx, :2]
    e = segments[seg_idx, 2:] - p
    w = p - o
    denom = d[:, 0] * e[:, 1] - d[:, 1] * e[:, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[:, 0] * e[:, 1] - w[:, 1] * e[:, 0]) / denom
        u = (w[:, 0] * d[:, 1] - w[:, 1] * d[:, 0]) / denom
    hit = (np.abs(denom) > 1e-12) & (t > 1e-6) & (u >= 0.0) & (u <= 1.0)
    out = np.full(n, np.inf)
    np.minimum.at(out, ray[hit], t[hit])
    out[out > max_range] = np.inf
    return out
