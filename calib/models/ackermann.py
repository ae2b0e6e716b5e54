"""Ackermann / car-like: driven rear axle, steered front axle as one virtual steering angle.

The bicycle equivalent: the front axle's two wheels become one wheel mid front axle whose
angle (the virtual steering angle) the steering sensor reports; the robot origin is mid
rear axle, where the body does not slide sideways.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from calib.models.base import Increments, KinematicModel
from contract.params import ACKERMANN, ACKERMANN_DUAL


def _bicycle(travel: np.ndarray, measured: np.ndarray, params: Mapping[str, float]) -> Increments:
    """Rear-axle travel and the mean measured steering angle of each step -> increments."""
    steer = params["steering_scale"] * measured + params["steering_offset"]
    return KinematicModel.arc(travel, np.tan(steer) / params["wheelbase"] * travel)


class Ackermann(KinematicModel):
    """D (rear wheel diameter), l (wheelbase), steering offset and scale.

    Joints: ``wheel`` (rear wheel rotation, cumulative rad), ``steering`` (measured virtual
    steering angle, rad). Real angle = steering_scale * measured + steering_offset;
    travel = D/2 * dphi; rotation = tan(angle) / l * travel.
    """

    model_params = ACKERMANN

    def increments(
        self, q_start: np.ndarray, q_end: np.ndarray, params: Mapping[str, float]
    ) -> Increments:
        travel = 0.5 * params["wheel_diameter"] * (q_end[:, 0] - q_start[:, 0])
        return _bicycle(travel, 0.5 * (q_start[:, 1] + q_end[:, 1]), params)


class AckermannDual(KinematicModel):
    """The car with an encoder on each rear wheel (same diameter D): the axle's travel is
    the mean of the two wheels' (the difference, their turn, is not used).

    Joints: ``rear_left``, ``rear_right`` (cumulative rad), ``steering`` (measured, rad).
    """

    model_params = ACKERMANN_DUAL

    def increments(
        self, q_start: np.ndarray, q_end: np.ndarray, params: Mapping[str, float]
    ) -> Increments:
        dq = q_end[:, :2] - q_start[:, :2]
        travel = 0.25 * params["wheel_diameter"] * (dq[:, 0] + dq[:, 1])
        return _bicycle(travel, 0.5 * (q_start[:, 2] + q_end[:, 2]), params)
