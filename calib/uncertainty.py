"""Uncertainty and observability at the optimum: Gauss-Newton covariance from the Jacobian."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.solve import Box, Solution

# A parameter the data constrain no better than this fraction of its box is unobservable.
OBSERVABLE_FRACTION = 0.25
EDGE = 0.98

MANOEUVRE_HINTS = {
    "wheel_diameter": "drive a longer distance",
    "wheel_radius_left": "drive a longer distance, with turns both ways",
    "wheel_radius_right": "drive a longer distance, with turns both ways",
    "wheelbase": "turn: drive curves of several radii (the calibration spiral)",
    "wheel_separation": "turn: drive curves of several radii (the calibration spiral)",
    "steering_offset": "drive straight and curved, turning both ways",
    "steering_scale": "turn with a wide range of steering angles, both ways",
    "laser_x": "turn both ways: the laser's lever arm shows only in rotation",
    "laser_y": "turn both ways: the laser's lever arm shows only in rotation",
    "laser_yaw": "drive straight stretches and turns",
    "time_offset": "change speed and turn rate (start, stop, reverse the spiral)",
}


@dataclass(frozen=True)
class Uncertainty:
    std: dict[str, float]
    covariance: np.ndarray  # of the estimated parameters, in SI
    singular_values: np.ndarray  # of the scaled Jacobian, largest first, relative
    unobservable: tuple[str, ...]
    at_edge: tuple[str, ...]

    @property
    def observable(self) -> bool:
        return not self.unobservable


def assess(solution: Solution, box: Box) -> Uncertainty:
    """Covariance sigma^2 (J^T J)^-1 in SI units, observability and edge-of-box checks."""
    jac = solution.jacobian
    _, s, vt = np.linalg.svd(jac, full_matrices=False)
    s_max = float(s[0]) if s.size and s[0] > 0 else 1.0
    s_safe = np.maximum(s, 1e-9 * s_max)
    cov_x = (vt.T / s_safe**2) @ vt * solution.sigma2
    cov = cov_x * np.outer(box.half, box.half)
    std_x = np.sqrt(np.diag(cov_x))
    std = {n: float(v) for n, v in zip(box.names, np.sqrt(np.diag(cov)), strict=True)}
    unobservable = tuple(
        n for n, v in zip(box.names, std_x, strict=True) if v > OBSERVABLE_FRACTION
    )
    at_edge = tuple(n for n, v in zip(box.names, solution.x, strict=True) if abs(v) > EDGE)
    return Uncertainty(std, cov, s / s_max, unobservable, at_edge)
