"""Mecanum: four wheels with rollers at 45 degrees; it moves in any direction and turns.

Origin at the centre of the four wheels. With wheel rotations w (fl, fr, rl, rr), radius
r, k = half the wheelbase plus half the track, and s the lateral scale (the share of the
sideways speed the rollers really deliver; they slip more sideways than along):
  forward  = r/4 (w_fl + w_fr + w_rl + w_rr)
  sideways = s r/4 (-w_fl + w_fr + w_rl - w_rr)      (+ = to the left)
  rotation = r/(4k) (-w_fl + w_fr - w_rl + w_rr)
Driving only forwards and turning leaves s unobservable: the manoeuvre sways sideways.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from calib.models.base import Increments, KinematicModel
from contract.params import MECANUM


class Mecanum(KinematicModel):
    """Joints: ``front_left``, ``front_right``, ``rear_left``, ``rear_right`` (cumulative
    rad, each positive when its wheel rolls the robot forwards)."""

    model_params = MECANUM

    def increments(
        self, q_start: np.ndarray, q_end: np.ndarray, params: Mapping[str, float]
    ) -> Increments:
        dq = q_end - q_start
        fl, fr, rl, rr = dq[:, 0], dq[:, 1], dq[:, 2], dq[:, 3]
        r4 = 0.25 * params["wheel_radius"]
        forward = r4 * (fl + fr + rl + rr)
        sideways = params["lateral_scale"] * r4 * (-fl + fr + rl - rr)
        dth = r4 / params["half_length_plus_width"] * (-fl + fr - rl + rr)
        # Along the mean heading of the step, as ``arc`` does for the other models.
        c, s = np.cos(0.5 * dth), np.sin(0.5 * dth)
        return c * forward - s * sideways, s * forward + c * sideways, dth
