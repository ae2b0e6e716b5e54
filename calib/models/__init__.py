"""Steering geometries behind one interface, found by name in a small registry.

Each model's joints and parameters are data in ``contract.params``; a model here adds
only its forward kinematics.
"""

from __future__ import annotations

from calib.models.ackermann import Ackermann, AckermannDual
from calib.models.base import Increments, KinematicModel
from calib.models.differential import Differential
from calib.models.mecanum import Mecanum
from calib.models.skid_steer import SkidSteer
from calib.models.tricycle import Tricycle
from calib.models.tricycle_asymmetric import TricycleAsymmetric

MODELS: dict[str, type[KinematicModel]] = {
    m.model_params.name: m
    for m in (
        Tricycle,
        Differential,
        Ackermann,
        AckermannDual,
        SkidSteer,
        Mecanum,
        TricycleAsymmetric,
    )
}


def get_model(name: str) -> KinematicModel:
    """The model registered as ``name``; ValueError lists the known ones."""
    try:
        return MODELS[name]()
    except KeyError:
        raise ValueError(f"unknown model {name!r}; known models: {sorted(MODELS)}") from None


__all__ = ["MODELS", "Increments", "KinematicModel", "get_model"]
