"""Tricycle: one driven and steered front wheel, robot origin mid rear axle."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from calib.models.base import Increments, KinematicModel
from contract.params import TRICYCLE


class Tricycle(KinematicModel):
    """Jarvis-like tricycle: D (wheel diameter), l (wheelbase), steering offset and scale.

    Joints: ``wheel`` (cumulative rotation, rad) and ``steering`` (measured angle, rad).
    Real steering angle = steering_scale * measured + steering_offset.
    """

    model_params = TRICYCLE

    def increments(
        self, q_start: np.ndarray, q_end: np.ndarray, params: Mapping[str, float]
    ) -> Increments:
        wheel_travel = 0.5 * params["wheel_diameter"] * (q_end[:, 0] - q_start[:, 0])
        measured = 0.5 * (q_start[:, 1] + q_end[:, 1])
        steer = params["steering_scale"] * measured + params["steering_offset"]
        distance = np.cos(steer) * wheel_travel
        dth = np.sin(steer) / params["wheelbase"] * wheel_travel
        return self.arc(distance, dth)
