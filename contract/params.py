"""Each steering geometry's joints and parameters as data: the one place for them.

A parameter's name, unit, whether it is an angle (radians in code, ``_deg`` in robot files,
degrees for people), whether it must be positive, its default (None: required), a default
search-box half-width, and the manoeuvre that makes it observable. The robot file, the
engine's models, the summary, the simulator and the benchmarks all look parameters up here.
Adding a model: its kinematics module in ``calib/models/`` and one ``ModelParams`` entry here.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class ParameterInfo:
    """One estimated quantity of a model (SI units; angles in rad)."""

    name: str
    unit: str = "m"  # SI unit of the value in code: m, rad, s, or "" (unitless)
    positive: bool = False
    default: float | None = None  # None: required in [initial]
    bound: float = 0.0  # a typical search-box half-width (SI), for plans and docs
    hint: str = "drive more varied motion"  # what to drive when it is unobservable

    @property
    def angle(self) -> bool:
        return self.unit == "rad"

    def human(self) -> tuple[float, str]:
        """Factor and unit that show the value to a person: deg, ms, mm, or unitless."""
        return {
            "rad": (math.degrees(1.0), "deg"),
            "s": (1e3, "ms"),
            "m": (1e3, "mm"),
        }.get(self.unit, (1.0, ""))


@dataclass(frozen=True)
class ModelParams:
    """A steering geometry's joint roles (robot-file ``[joints]`` keys) and parameters."""

    name: str
    joint_roles: tuple[str, ...]
    parameters: tuple[ParameterInfo, ...]

    def all_parameters(self) -> tuple[ParameterInfo, ...]:
        """The model's own parameters, then the laser pose and clock offset every model has."""
        return self.parameters + COMMON_PARAMETERS


_TURN_BOTH_WAYS = "turn both ways: the laser's lever arm shows only in rotation"

# The laser's pose on the robot and the clock offset: every model estimates these.
COMMON_PARAMETERS = (
    ParameterInfo("laser_x", bound=0.02, hint=_TURN_BOTH_WAYS),
    ParameterInfo("laser_y", bound=0.02, hint=_TURN_BOTH_WAYS),
    ParameterInfo("laser_yaw", unit="rad", bound=math.radians(2.5),
                  hint="drive straight stretches and turns"),
    ParameterInfo("time_offset", unit="s", default=0.0, bound=0.05,
                  hint="change speed and turn rate (start, stop, reverse the spiral)"),
)

TRICYCLE = ModelParams(
    "tricycle",
    ("wheel", "steering"),
    (
        ParameterInfo("wheel_diameter", positive=True, bound=0.01,
                      hint="drive a longer distance"),
        ParameterInfo("wheelbase", positive=True, bound=0.025,
                      hint="turn: drive curves of several radii (the calibration spiral)"),
        ParameterInfo("steering_offset", unit="rad", bound=math.radians(2.5),
                      hint="drive straight and curved, turning both ways"),
        ParameterInfo("steering_scale", unit="", positive=True, default=1.0, bound=0.05,
                      hint="turn with a wide range of steering angles, both ways"),
    ),
)

DIFFERENTIAL = ModelParams(
    "differential",
    ("left", "right"),
    (
        ParameterInfo("wheel_radius_left", positive=True, bound=0.005,
                      hint="drive a longer distance, with turns both ways"),
        ParameterInfo("wheel_radius_right", positive=True, bound=0.005,
                      hint="drive a longer distance, with turns both ways"),
        ParameterInfo("wheel_separation", positive=True, bound=0.02,
                      hint="turn: drive curves of several radii (the calibration spiral)"),
    ),
)

MODELS: dict[str, ModelParams] = {m.name: m for m in (TRICYCLE, DIFFERENTIAL)}


def model_params(name: str) -> ModelParams:
    """The parameter table of model ``name``; ValueError lists the known models."""
    try:
        return MODELS[name]
    except KeyError:
        raise ValueError(f"unknown model {name!r}; known models: {sorted(MODELS)}") from None


def parameter(name: str) -> ParameterInfo:
    """The parameter called ``name`` in any model; KeyError when no model has it."""
    for model in MODELS.values():
        for info in model.all_parameters():
            if info.name == name:
                return info
    raise KeyError(name)


def is_angle(name: str) -> bool:
    """Whether a parameter is an angle (rad in code, deg for people)."""
    try:
        return parameter(name).angle
    except KeyError:
        return False


def human_unit(name: str) -> tuple[float, str]:
    """Factor and unit that show a parameter to a person: deg, ms, mm, or unitless."""
    try:
        return parameter(name).human()
    except KeyError:
        return 1e3, "mm"


def hint(name: str) -> str:
    """The manoeuvre that makes parameter ``name`` observable."""
    try:
        return parameter(name).hint
    except KeyError:
        return "drive more varied motion"


# The laser's pose on the robot, in this order wherever it is an (x, y, yaw) vector.
LASER_POSE = ("laser_x", "laser_y", "laser_yaw")


def laser_pose(p: Mapping[str, float]) -> tuple[float, float, float]:
    """The laser's pose on the robot (x, y in m, yaw in rad) from a parameter dict."""
    x, y, yaw = (float(p[n]) for n in LASER_POSE)
    return x, y, yaw


def joint_clock(laser_times: Any, p: Mapping[str, float]) -> Any:
    """Laser-clock times (s; a float or an array) on the joint clock: minus time_offset."""
    return laser_times - p.get("time_offset", 0.0)
