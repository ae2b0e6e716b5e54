"""Calibrated parameters in the forms other tools load as is (pure functions, no I/O).

``ros_params_yaml``: a ROS 2 parameter file (``ros__parameters``); ``calibration_toml``: the
robot file's ``[initial]`` table with the calibrated values, in the file's own keys and
units; ``urdf_snippet`` and ``tf_static``: the laser's pose on the robot as a fixed URDF
joint or a ``tf2_msgs/msg/TFMessage`` for ``/tf_static``. Values in SI and radians except
where a robot file key says ``_deg``. A robot with several lasers ([lasers]) gets one frame
per laser (``laser_frames``): a URDF joint each, one transform each in the TFMessage, its
keys ``front.laser_x`` ... in the YAML and TOML (TOML dotted keys: a table per laser).
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping
from typing import Any

import yaml

from contract.params import is_angle, laser_pose
from contract.robotfile import RobotFile


def _quoted(text: str) -> str:
    """A double-quoted YAML/TOML string (both accept JSON-style escapes for these)."""
    escaped = text.replace("\\", "\\\\").replace('"', '\\"')
    return f'"{escaped}"'


def ros_params_yaml(parameters: Mapping[str, float], node: str = "/**") -> str:
    """A ROS 2 parameter file giving ``node`` the parameters (SI, rad) as doubles, written
    by PyYAML (its floats read as floats in YAML 1.1 and 1.2: always a '.')."""
    doc = {node: {"ros__parameters": {k: float(v) for k, v in parameters.items()}}}
    return yaml.safe_dump(doc, default_flow_style=False, sort_keys=False)


def degree_keys(robot_doc: Mapping[str, Any] | None) -> set[str] | None:
    """Parameters a parsed robot file gives in degrees (``[initial]`` keys ending in _deg)."""
    if robot_doc is None:
        return None
    initial = robot_doc.get("initial", {})
    keys = [f"{k}.{sub}" for k, v in initial.items() if isinstance(v, dict) for sub in v]
    keys += [k for k in initial if not isinstance(initial[k], dict)]
    return {k.removesuffix("_deg") for k in keys if k.endswith("_deg")}


def laser_frames(spec: RobotFile, single: str = "laser") -> dict[str | None, str]:
    """The frame of each laser to export: ``{None: single}`` for a robot with one laser,
    else each [lasers] name and its frame_id."""
    if not spec.lasers:
        return {None: single}
    return {name: laser.frame_id or name for name, laser in spec.lasers.items()}


def calibration_toml(
    parameters: Mapping[str, float],
    spec: RobotFile,
    in_degrees: Collection[str] | None = None,
) -> str:
    """An ``[initial]`` table for ``spec``'s robot file holding ``parameters``.

    Angles named in ``in_degrees`` (see :func:`degree_keys`) are written as ``NAME_deg``
    in degrees, the others in SI and radians; by default every angle is written in degrees,
    as the README's robot file does. Parameters the model does not know are left out.
    """
    known = {p.name for p in spec.model_params.all_parameters()}
    lines = [f"# calibrated values for robot {_quoted(spec.robot_id)} ({spec.model})", "[initial]"]
    for name, value in parameters.items():
        if name not in known:
            continue
        degrees = is_angle(name) and (in_degrees is None or name in in_degrees)
        if degrees:
            lines.append(f"{name}_deg = {math.degrees(value)!r}")
        else:
            lines.append(f"{name} = {float(value)!r}")
    return "\n".join(lines) + "\n"


def static_frames(
    spec: RobotFile, parameters: Mapping[str, float], parent: str = "base_link"
) -> list[tuple[float, float, float, str, str]]:
    """(x, y, yaw, parent, child) of each laser frame (one laser: child ``laser``), for the
    recorder's ``/tf_static``."""
    return [
        (*laser_pose(parameters, laser), parent, frame)
        for laser, frame in laser_frames(spec).items()
    ]


def urdf_snippet(
    parameters: Mapping[str, float], parent: str = "base_link", child: str = "laser",
    laser: str | None = None,
) -> str:
    """A fixed URDF joint that places ``child`` (the laser frame; with ``laser``, that
    laser's pose) on ``parent``."""
    x, y, yaw = laser_pose(parameters, laser)
    return (
        f'<joint name="{child}_joint" type="fixed">\n'
        f'  <parent link="{parent}"/>\n'
        f'  <child link="{child}"/>\n'
        f'  <origin xyz="{x!r} {y!r} 0.0" rpy="0.0 0.0 {yaw!r}"/>\n'
        "</joint>\n"
    )


def tf_static(
    parameters: Mapping[str, float],
    parent: str = "base_link",
    child: str = "laser",
    stamp_ns: int = 0,
    frames: Mapping[str | None, str] | None = None,
) -> dict[str, Any]:
    """A ``tf2_msgs/msg/TFMessage`` (as a dict in the ROS 2 layout) for ``/tf_static``;
    with ``frames`` (see :func:`laser_frames`), one transform per laser."""
    frames = {None: child} if frames is None else frames
    return {
        "transforms": [
            _transform(parameters, parent, frame, laser, stamp_ns)
            for laser, frame in frames.items()
        ]
    }


def _transform(
    parameters: Mapping[str, float], parent: str, child: str, laser: str | None, stamp_ns: int
) -> dict[str, Any]:
    x, y, yaw = laser_pose(parameters, laser)
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return {
        "header": {
            "stamp": {"sec": sec, "nanosec": nanosec},
            "frame_id": parent,
        },
        "child_frame_id": child,
        "transform": {
            "translation": {"x": x, "y": y, "z": 0.0},
            "rotation": {
                "x": 0.0,
                "y": 0.0,
                "z": math.sin(0.5 * yaw),
                "w": math.cos(0.5 * yaw),
            },
        },
    }
