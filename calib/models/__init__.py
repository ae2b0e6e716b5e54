"""Steering geometries behind one interface, found by name in a small registry."""

from __future__ import annotations

import math

from calib.models.base import Increments, KinematicModel, ParameterInfo
from calib.models.differential import Differential
from calib.models.tricycle import Tricycle

MODELS: dict[str, type[KinematicModel]] = {m.name: m for m in (Tricycle, Differential)}

# Parameters every model shares: the laser's pose on the robot and the clock offset.
COMMON_PARAMETERS = (
    ParameterInfo("laser_x"),
    ParameterInfo("laser_y"),
    ParameterInfo("laser_yaw", angle=True),
    ParameterInfo("time_offset", default=0.0),
)


def get_model(name: str) -> KinematicModel:
    """The model registered as ``name``; ValueError lists the known ones."""
    try:
        return MODELS[name]()
    except KeyError:
        raise ValueError(f"unknown model {name!r}; known models: {sorted(MODELS)}") from None


def all_parameters(model: KinematicModel) -> tuple[ParameterInfo, ...]:
    return model.parameters + COMMON_PARAMETERS


def is_angle(name: str) -> bool:
    """Whether a parameter of any registered model is an angle (rad in code, deg for people)."""
    infos = [p for m in MODELS.values() for p in m.parameters] + list(COMMON_PARAMETERS)
    return any(p.name == name and p.angle for p in infos)


def human_unit(name: str) -> tuple[float, str]:
    """Factor and unit that show a parameter to a person: deg, ms, mm, or unitless."""
    if is_angle(name):
        return math.degrees(1.0), "deg"
    if name == "time_offset":
        return 1e3, "ms"
    if name == "steering_scale":
        return 1.0, ""
    return 1e3, "mm"


__all__ = [
    "COMMON_PARAMETERS",
    "MODELS",
    "Increments",
    "KinematicModel",
    "ParameterInfo",
    "all_parameters",
    "get_model",
    "human_unit",
    "is_angle",
]
