"""Steering geometries behind one interface, found by name in a small registry."""

from __future__ import annotations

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


__all__ = [
    "COMMON_PARAMETERS",
    "MODELS",
    "Increments",
    "KinematicModel",
    "ParameterInfo",
    "all_parameters",
    "get_model",
]
