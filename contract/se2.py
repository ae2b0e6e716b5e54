"""Planar rigid transforms as (..., 3) arrays (x, y, theta), vectorised over leading axes."""

from __future__ import annotations

import numpy as np


def wrap(angle: np.ndarray | float) -> np.ndarray:
    """Angle(s) wrapped to [-pi, pi)."""
    wrapped: np.ndarray = (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi
    return wrapped


def compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a * b: the transform b expressed in a's parent frame."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    return np.stack(
        (
            a[..., 0] + c * b[..., 0] - s * b[..., 1],
            a[..., 1] + s * b[..., 0] + c * b[..., 1],
            a[..., 2] + b[..., 2],
        ),
        axis=-1,
    )


def inverse(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    return np.stack(
        (-c * a[..., 0] - s * a[..., 1], s * a[..., 0] - c * a[..., 1], -a[..., 2]), axis=-1
    )


def relative(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """inverse(a) * b: pose b seen from pose a."""
    return compose(inverse(a), b)


def conjugate(x: np.ndarray, t: np.ndarray) -> np.ndarray:
    """x * t * x^-1: a motion t of a frame mounted at x, expressed in the parent frame."""
    return compose(compose(x, t), inverse(x))


def transform_points(pose: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Points (N, 2) mapped by one pose, or by one pose per point (poses (N, 3))."""
    pose = np.asarray(pose, dtype=float)
    c, s = np.cos(pose[..., 2]), np.sin(pose[..., 2])
    x, y = points[..., 0], points[..., 1]
    return np.stack((pose[..., 0] + c * x - s * y, pose[..., 1] + s * x + c * y), axis=-1)


def to_matrix(pose: np.ndarray) -> np.ndarray:
    """A 4x4 homogeneous matrix of one planar pose (z = 0), as KISS-ICP takes it."""
    x, y, th = (float(v) for v in pose)
    m = np.eye(4)
    m[0, 0] = m[1, 1] = np.cos(th)
    m[1, 0] = np.sin(th)
    m[0, 1] = -m[1, 0]
    m[0, 3], m[1, 3] = x, y
    return m


def from_matrix(m: np.ndarray) -> np.ndarray:
    return np.array([m[0, 3], m[1, 3], np.arctan2(m[1, 0], m[0, 0])])
