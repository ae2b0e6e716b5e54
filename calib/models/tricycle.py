"""Tricycle: one driven and steered front wheel, robot origin mid rear axle."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from calib.models.base import Increments, KinematicModel, ParameterInfo


class Tricycle(KinematicModel):
    """Jarvis-like tricycle: D (wheel diameter), l (wheelbase), steering offset and scale.

    Joints: ``wheel`` (cumulative rotation, rad) and ``steering`` (measured angle, rad).
    Real steering angle = steering_scale * measured + steering_offset.
    """

    name = "tricycle"
    joint_roles = ("wheel", "steering")
    parameters = (
        ParameterInfo("wheel_diameter", positive=True),
        ParameterInfo("wheelbase", positive=True),
        ParameterInfo("steering_offset", angle=True),
        ParameterInfo("steering_scale", positive=True, default=1.0),
    )

    def increments(
        self, q_start: np.ndarray, q_end: np.ndarray, p: Mapping[str, float]
    ) -> Increments:
        wheel_travel = 0.5 * p["wheel_diameter"] * (q_end[:, 0] - q_start[:, 0])
        measured = 0.5 * (q_start[:, 1] + q_end[:, 1])
        steer = p["steering_scale"] * measured + p["steering_offset"]
        distance = np.cos(steer) * wheel_travel
        dth = np.sin(steer) / p["wheelbase"] * wheel_travel
        return self.arc(distance, dth)
