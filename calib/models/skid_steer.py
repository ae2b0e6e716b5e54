"""Skid-steer: four wheels on two sides (chained or each with an encoder), no steering.

It turns by skidding: the wheels slip sideways and along, so the plain differential
model only fits with *effective* values. The effective track is the lever that explains
the body's rotation from the two sides' speeds (wider than the geometric track, often
1.2 to 2 times it, depending on the floor and the load); the effective radii explain its
travel. Each side's travel is its two wheels' mean rotation times that side's radius.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from calib.models.base import Increments, KinematicModel
from contract.params import SKID_STEER


class SkidSteer(KinematicModel):
    """Effective radii r_l, r_r and effective track B.

    Joints: ``front_left``, ``rear_left``, ``front_right``, ``rear_right`` (cumulative rad).
    travel = (r_r * dphi_right + r_l * dphi_left) / 2, rotation = (r_r * dphi_right -
    r_l * dphi_left) / B, each side's dphi the mean of its two wheels.
    """

    model_params = SKID_STEER

    def increments(
        self, q_start: np.ndarray, q_end: np.ndarray, params: Mapping[str, float]
    ) -> Increments:
        dq = q_end - q_start
        left = 0.5 * params["wheel_radius_left"] * (dq[:, 0] + dq[:, 1])
        right = 0.5 * params["wheel_radius_right"] * (dq[:, 2] + dq[:, 3])
        return self.arc(0.5 * (right + left), (right - left) / params["effective_track"])
