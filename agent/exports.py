"""Calibrated parameters in the formats other tools load: robot-file TOML, ROS 2 YAML."""

from __future__ import annotations

import json
import math

from contract.params import is_angle
from contract.robotfile import RobotSpec


def calibration_toml(parameters: dict[str, float], spec: RobotSpec) -> str:
    """An ``[initial]`` table in the robot file's own keys and units (``_deg`` for angles)."""
    lines = [f"# calibration of robot {spec.robot_id} ({spec.model}); SI units", "[initial]"]
    for name in spec.initial:
        value = float(parameters[name])
        if is_angle(name):
            lines.append(f"{name}_deg = {math.degrees(value)!r}")
        else:
            lines.append(f"{name} = {value!r}")
    return "\n".join(lines) + "\n"


def ros_params_yaml(parameters: dict[str, float], node: str = "/**") -> str:
    """The parameters as a ROS 2 parameter file (SI units, radians)."""
    lines = [f"{json.dumps(node)}:", "  ros__parameters:"]
    for name, value in parameters.items():
        lines.append(f"    {name}: {float(value)!r}")
    return "\n".join(lines) + "\n"
