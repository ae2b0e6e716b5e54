"""The log contract's ROS 2 messages: definitions to embed in MCAP, and message builders.

Logs are MCAP with ROS 2 (cdr) messages, so they open in Foxglove and ROS 2 tools. Each
builder returns a message as a dict in the ROS 2 layout, ready for ``LogWriter.write``.
Stamps are int64 nanoseconds on the host clock; lengths in m, angles in rad.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

SEPARATOR = "=" * 80

_TIME = "int32 sec\nuint32 nanosec\n"
_HEADER = "builtin_interfaces/Time stamp\nstring frame_id\n"
_DEPENDENCIES = {
    "builtin_interfaces/Time": _TIME,
    "std_msgs/Header": _HEADER,
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Quaternion": "float64 x\nfloat64 y\nfloat64 z\nfloat64 w\n",
    "geometry_msgs/Pose": "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n",
    "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Transform": (
        "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n"
    ),
    "geometry_msgs/TransformStamped": (
        "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform\n"
    ),
}

# Main definitions and the dependencies each needs, in the order they are embedded.
SCHEMAS: dict[str, tuple[str, tuple[str, ...]]] = {
    "sensor_msgs/msg/LaserScan": (
        "std_msgs/Header header\nfloat32 angle_min\nfloat32 angle_max\n"
        "float32 angle_increment\nfloat32 time_increment\nfloat32 scan_time\n"
        "float32 range_min\nfloat32 range_max\nfloat32[] ranges\nfloat32[] intensities\n",
        ("std_msgs/Header", "builtin_interfaces/Time"),
    ),
    "sensor_msgs/msg/JointState": (
        "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\n"
        "float64[] effort\n",
        ("std_msgs/Header", "builtin_interfaces/Time"),
    ),
    "geometry_msgs/msg/PoseStamped": (
        "std_msgs/Header header\ngeometry_msgs/Pose pose\n",
        (
            "std_msgs/Header",
            "builtin_interfaces/Time",
            "geometry_msgs/Pose",
            "geometry_msgs/Point",
            "geometry_msgs/Quaternion",
        ),
    ),
    "can_msgs/msg/Frame": (
        "std_msgs/Header header\nuint32 id\nbool is_rtr\nbool is_extended\nbool is_error\n"
        "uint8 dlc\nuint8[8] data\n",
        ("std_msgs/Header", "builtin_interfaces/Time"),
    ),
    "std_msgs/msg/String": ("string data\n", ()),
    "tf2_msgs/msg/TFMessage": (
        "geometry_msgs/TransformStamped[] transforms\n",
        (
            "geometry_msgs/TransformStamped",
            "std_msgs/Header",
            "builtin_interfaces/Time",
            "geometry_msgs/Transform",
            "geometry_msgs/Vector3",
            "geometry_msgs/Quaternion",
        ),
    ),
}


def schema_text(name: str) -> str:
    """The full ROS 2 message definition of ``name`` with its dependencies embedded."""
    main, deps = SCHEMAS[name]
    parts = [main]
    for dep in deps:
        parts.append(f"{SEPARATOR}\nMSG: {dep}\n{_DEPENDENCIES[dep]}")
    return "\n".join(parts)


def stamp_ns(header: Any) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def yaw_of(q: Any) -> float:
    """Yaw of a quaternion (rotation about z; roll and pitch are ignored)."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def ros_time(ns: int) -> dict[str, int]:
    return {"sec": int(ns // 1_000_000_000), "nanosec": int(ns % 1_000_000_000)}


def quaternion_z(yaw: float) -> dict[str, float]:
    return {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2.0), "w": math.cos(yaw / 2.0)}


def joint_state_message(stamp: int, names: list[str], positions: list[float]) -> dict[str, Any]:
    """A ``sensor_msgs/msg/JointState`` dict (positions only) stamped ``stamp`` ns."""
    return {
        "header": {"stamp": ros_time(stamp), "frame_id": ""},
        "name": list(names),
        "position": [float(p) for p in positions],
        "velocity": [],
        "effort": [],
    }


def laser_scan_message(
    stamp: int,
    ranges: np.ndarray,
    *,
    angle_min: float,
    angle_increment: float,
    time_increment: float,
    scan_time: float,
    range_min: float,
    range_max: float,
    frame_id: str = "laser",
    intensities: np.ndarray | None = None,
) -> dict[str, Any]:
    """A ``sensor_msgs/msg/LaserScan`` dict stamped ``stamp`` ns (no return = inf)."""
    n = len(ranges)
    return {
        "header": {"stamp": ros_time(stamp), "frame_id": frame_id},
        "angle_min": angle_min,
        "angle_max": angle_min + angle_increment * (n - 1),
        "angle_increment": angle_increment,
        "time_increment": time_increment,
        "scan_time": scan_time,
        "range_min": range_min,
        "range_max": range_max,
        "ranges": np.asarray(ranges, dtype=np.float32).tolist(),
        "intensities": [] if intensities is None else list(map(float, intensities)),
    }


def pose_stamped_message(
    stamp: int, x: float, y: float, yaw: float, frame_id: str = "map"
) -> dict[str, Any]:
    """A ``geometry_msgs/msg/PoseStamped`` dict of a planar pose (m, rad)."""
    return {
        "header": {"stamp": ros_time(stamp), "frame_id": frame_id},
        "pose": {
            "position": {"x": float(x), "y": float(y), "z": 0.0},
            "orientation": quaternion_z(float(yaw)),
        },
    }


def string_message(text: str) -> dict[str, Any]:
    """A ``std_msgs/msg/String`` dict."""
    return {"data": text}


def event_message(event: dict[str, Any]) -> dict[str, Any]:
    """An agent event (a JSON object) as a ``std_msgs/msg/String`` for ``/selfcal/events``."""
    return string_message(json.dumps(event, sort_keys=True, allow_nan=False))


def transform_message(
    stamp: int, parent: str, child: str, x: float, y: float, yaw: float
) -> dict[str, Any]:
    """A planar ``geometry_msgs/msg/TransformStamped`` dict: ``child``'s pose in ``parent``."""
    return {
        "header": {"stamp": ros_time(stamp), "frame_id": parent},
        "child_frame_id": child,
        "transform": {
            "translation": {"x": float(x), "y": float(y), "z": 0.0},
            "rotation": quaternion_z(float(yaw)),
        },
    }


def tf_message(transforms: list[dict[str, Any]]) -> dict[str, Any]:
    """A ``tf2_msgs/msg/TFMessage`` dict (for ``/tf_static``: the laser on the robot)."""
    return {"transforms": list(transforms)}
