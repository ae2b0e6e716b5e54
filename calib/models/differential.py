"""Differential drive: two driven wheels on one axle, robot origin mid axle."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from calib.models.base import Increments, KinematicModel
from contract.params import DIFFERENTIAL


class Differential(KinematicModel):
    """Wheel radii r_l, r_r and separation b. Joints: ``left``, ``right`` (cumulative, rad)."""

    model_params = DIFFERENTIAL

    def increments(
        self, q_start: np.ndarray, q_end: np.ndarray, params: Mapping[str, float]
    ) -> Increments:
        left = params["wheel_radius_left"] * (q_end[:, 0] - q_start[:, 0])
        right = params["wheel_radius_right"] * (q_end[:, 1] - q_start[:, 1])
        return self.arc(0.5 * (right + left), (right - left) / params["wheel_separation"])
