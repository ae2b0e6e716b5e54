"""A 2D world of line segments (room, pillars, clutter) and vectorised ray casting."""

from __future__ import annotations

import numpy as np


def box_segments(cx: float, cy: float, w: float, h: float, yaw: float = 0.0) -> np.ndarray:
    """The four sides (4, 4) of a w x h rectangle centred at (cx, cy)."""
    c, s = np.cos(yaw), np.sin(yaw)
    corners = np.array([[-w, -h], [w, -h], [w, h], [-w, h]]) * 0.5
    pts = corners @ np.array([[c, s], [-s, c]]) + (cx, cy)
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
            parts.append(box_segments(c[0], c[1], *rng.uniform(0.2, 0.6, 2), rng.uniform(0, np.pi)))
        else:
            parts.append(circle_segments(c[0], c[1], rng.uniform(0.1, 0.25)))
        placed += 1
    return np.vstack(parts)


def raycast(
    origins: np.ndarray, angles: np.ndarray, segments: np.ndarray, max_range: float
) -> np.ndarray:
    """Distance along each ray (origins (N, 2), angles (N,)) to the nearest segment; inf if
    none within ``max_range``."""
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
