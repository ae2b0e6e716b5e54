"""``[agent.watch]``: the drift watch's settings, defaults and bounds in this one place.

Each field's default and bound is written once, here. ``[agent.watch.min_change]`` maps
parameter names to the smallest change that counts as a drift (SI; angles as ``name_deg``
in degrees or ``name`` in rad, checked with the model's parameters by the robot file's
loader); a parameter not named there gets ``default_min_change(name)``.
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import Field

from contract.schema import Number, Section

# The smallest change that counts as a drift, by parameter (SI, rad). A knock of the laser
# by a degree must count, a healthy robot's window-to-window scatter (about 0.05 deg,
# 0.5 mm) must not.
MIN_CHANGE: dict[str, float] = {
    "laser_yaw": math.radians(0.3),
    "laser_x": 0.004,
    "laser_y": 0.004,
    "wheel_diameter": 0.0005,
    "wheel_radius": 0.00025,
    "wheel_radius_left": 0.00025,
    "wheel_radius_right": 0.00025,
    "wheelbase": 0.005,
    "wheel_separation": 0.005,
    "effective_track": 0.005,
    "half_length_plus_width": 0.005,
    "time_offset": 0.005,
}
MIN_CHANGE_ANGLE = math.radians(0.3)  # any other angle (steering offsets, ...)
MIN_CHANGE_OTHER = 0.005  # any other parameter (lengths in m, scales)


def default_min_change(name: str, is_angle: bool = False) -> float:
    """The built-in minimum change of parameter ``name`` (SI, rad); a laser's
    ``front.laser_yaw`` has ``laser_yaw``'s."""
    name = name.rpartition(".")[2]
    if name in MIN_CHANGE:
        return MIN_CHANGE[name]
    return MIN_CHANGE_ANGLE if is_angle else MIN_CHANGE_OTHER


class WatchSection(Section):
    """``[agent.watch]``: calibrate windows of ordinary driving and judge each against the
    calibration in force; a drift confirmed by ``confirm`` agreeing windows is announced
    (``propose``), also applied when it passes the gates (``auto``), or nothing (``off``)."""

    mode: Literal["propose", "auto", "off"] = "propose"
    window_s: Number = Field(60.0, ge=10.0, le=1800.0)  # s
    every_s: Number = Field(15.0, ge=1.0)  # s between window ends
    min_travel: Number = Field(8.0, ge=0.0)  # m in a window
    min_turn: Number = Field(math.pi, ge=0.0)  # rad of |turn| in it
    z_threshold: Number = Field(10.0, gt=0.0)  # combined sigma
    confirm: int = Field(2, ge=1, le=100)  # agreeing windows
    keep: int = Field(2000, ge=1)  # judged windows kept on disk
    min_change: dict[str, float] = Field(default_factory=dict)  # parameter -> SI, rad

    def change_needed(self, name: str, is_angle: bool = False) -> float:
        """The smallest change of ``name`` that counts as a drift (SI, rad)."""
        return self.min_change.get(name, default_min_change(name, is_angle))
