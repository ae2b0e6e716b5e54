"""Scans of a simulated room taken standing still, for the matcher's tests: a URG-04LX's
layout (``ScannerModel.urg04lx()``: 682 beams over 240 deg, 5.6 m), each scan raycast
from one pose, with range noise if asked (no sweep, no outliers)."""

from __future__ import annotations

import numpy as np

from calib.matching import scan_points
from drivers.sim.scanner import ScannerModel
from drivers.sim.world import raycast

URG = ScannerModel.urg04lx()
ANGLES = URG.angle_min + np.arange(URG.beams) * URG.angle_increment


def still_scan(
    pose: np.ndarray, world: np.ndarray, noise: float = 0.0,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """The points the scanner at ``pose`` (x, y, heading) sees of ``world``'s segments,
    each range with ``noise`` (m, drawn from ``rng``) and cut at the scanner's range."""
    r = raycast(np.repeat(pose[None, :2], URG.beams, 0), pose[2] + ANGLES, world, 100.0)
    if noise:
        assert rng is not None, "noise needs an rng"
        r = r + rng.normal(0.0, noise, URG.beams)
    r[r > URG.range_max] = np.inf
    return scan_points(r, ANGLES)
