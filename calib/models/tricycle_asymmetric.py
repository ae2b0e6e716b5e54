"""Tricycle with separate steering offsets for forward and reverse driving.

Backlash in the steering gear shifts the wheel's real angle one way when it pushes and
the other way when it pulls: the offset while the wheel rolls forwards differs from the
one in reverse. Otherwise the tricycle (``calib.models.tricycle``). A log driven only one
way leaves the other offset unobservable: the manoeuvre adds the spiral pair in reverse.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from calib.models.base import Increments, KinematicModel
from contract.params import TRICYCLE_ASYMMETRIC


class TricycleAsymmetric(KinematicModel):
    """D, l, steering_offset_forward, steering_offset_reverse, steering_scale.

    Joints: ``wheel`` (cumulative rad), ``steering`` (measured angle, rad). A step whose
    wheel rolls backwards uses the reverse offset.
    """

    model_params = TRICYCLE_ASYMMETRIC

    def increments(
        self, q_start: np.ndarray, q_end: np.ndarray, params: Mapping[str, float]
    ) -> Increments:
        dphi = q_end[:, 0] - q_start[:, 0]
        wheel_travel = 0.5 * params["wheel_diameter"] * dphi
        offset = np.where(
            dphi >= 0.0, params["steering_offset_forward"], params["steering_offset_reverse"]
        )
        steer = params["steering_scale"] * 0.5 * (q_start[:, 1] + q_end[:, 1]) + offset
        distance = np.cos(steer) * wheel_travel
        return self.arc(distance, np.sin(steer) / params["wheelbase"] * wheel_travel)
