"""The simulator's reference robots: each model's joints, initial guess and search box."""

from __future__ import annotations

import math
from typing import TypedDict


class Reference(TypedDict):
    """A reference robot: joint roles -> names, initial guess and box half-widths (SI, rad)."""

    joints: dict[str, str]
    initial: dict[str, float]
    bounds: dict[str, float]


# The reference robots' initial guess and box (docs/method.md for the tricycle).
REFERENCE: dict[str, Reference] = {
    "tricycle": {
        "joints": {"wheel": "front_wheel", "steering": "steering"},
        "initial": {
            "wheel_diameter": 0.1522,
            "wheelbase": 0.5891,
            "steering_offset": math.radians(-56.72),
            "laser_x": 0.194,
            "laser_y": 0.0,
            "laser_yaw": 0.0,
            "time_offset": 0.0,
        },
        "bounds": {
            "wheel_diameter": 0.01,
            "wheelbase": 0.025,
            "steering_offset": math.radians(2.5),
            "laser_x": 0.02,
            "laser_y": 0.02,
            "laser_yaw": math.radians(2.5),
            "time_offset": 0.05,
        },
    },
    "differential": {
        "joints": {"left": "left_wheel", "right": "right_wheel"},
        "initial": {
            "wheel_radius_left": 0.075,
            "wheel_radius_right": 0.075,
            "wheel_separation": 0.4,
            "laser_x": 0.15,
            "laser_y": 0.0,
            "laser_yaw": 0.0,
            "time_offset": 0.0,
        },
        "bounds": {
            "wheel_radius_left": 0.005,
            "wheel_radius_right": 0.005,
            "wheel_separation": 0.03,
            "laser_x": 0.03,
            "laser_y": 0.03,
            "laser_yaw": math.radians(3.0),
            "time_offset": 0.05,
        },
    },
}


def _reference(joints: dict[str, str], initial: dict[str, float], bounds: dict[str, float],
               laser_x: float) -> Reference:
    """A reference robot with the common laser pose (mid, straight ahead) and its box."""
    return {
        "joints": joints,
        "initial": {**initial, "laser_x": laser_x, "laser_y": 0.0, "laser_yaw": 0.0,
                    "time_offset": 0.0},
        "bounds": {**bounds, "laser_x": 0.02, "laser_y": 0.02,
                   "laser_yaw": math.radians(2.5), "time_offset": 0.05},
    }


_CAR = {
    "wheel_diameter": 0.25,
    "wheelbase": 0.45,
    "steering_offset": math.radians(1.0),
    "steering_scale": 1.0,
}
_CAR_BOX = {
    "wheel_diameter": 0.01,
    "wheelbase": 0.025,
    "steering_offset": math.radians(2.5),
    "steering_scale": 0.05,
}
REFERENCE.update(
    {
        # A small car-like robot: 25 cm rear wheels, 45 cm wheelbase (29 deg of steering
        # on the spiral's tightest 0.8 m radius). tan(scale * angle) / wheelbase is nearly
        # scale * angle / wheelbase, so the two are almost confounded: give one of them.
        # One encoder: the wheelbase measured (fixed), the steering's offset and scale
        # estimated; two encoders: the wheelbase estimated, the scale fixed at 1.
        "ackermann": _reference(
            {"wheel": "rear_wheel", "steering": "steering"},
            _CAR,
            {**_CAR_BOX, "wheelbase": 0.0},
            0.30,
        ),
        "ackermann_dual": _reference(
            {"rear_left": "rear_left_wheel", "rear_right": "rear_right_wheel",
             "steering": "steering"},
            _CAR,
            {**_CAR_BOX, "steering_scale": 0.0},
            0.30,
        ),
        # Skid-steer: 10 cm wheels, a 0.5 m geometric track; the guess for the effective
        # track is 1.3 times the geometric one, +- 0.1 m.
        "skid_steer": _reference(
            {"front_left": "front_left_wheel", "rear_left": "rear_left_wheel",
             "front_right": "front_right_wheel", "rear_right": "rear_right_wheel"},
            {"wheel_radius_left": 0.1, "wheel_radius_right": 0.1, "effective_track": 0.65},
            {"wheel_radius_left": 0.005, "wheel_radius_right": 0.005, "effective_track": 0.1},
            0.25,
        ),
        # Mecanum: 76 mm wheels, half-length 0.25 + half-width 0.2 m, lateral scale 1 +- 5%.
        "mecanum": _reference(
            {"front_left": "front_left_wheel", "front_right": "front_right_wheel",
             "rear_left": "rear_left_wheel", "rear_right": "rear_right_wheel"},
            {"wheel_radius": 0.076, "half_length_plus_width": 0.45, "lateral_scale": 1.0},
            {"wheel_radius": 0.004, "half_length_plus_width": 0.03, "lateral_scale": 0.05},
            0.25,
        ),
        # An AGV tricycle with backlash: 20 cm wheel, 75 cm wheelbase, both offsets near 0.
        "tricycle_asymmetric": _reference(
            {"wheel": "drive_wheel", "steering": "steering"},
            {"wheel_diameter": 0.2, "wheelbase": 0.75, "steering_offset_forward": 0.0,
             "steering_offset_reverse": 0.0},
            {"wheel_diameter": 0.01, "wheelbase": 0.025,
             "steering_offset_forward": math.radians(2.5),
             "steering_offset_reverse": math.radians(2.5)},
            0.35,
        ),
    }
)
