"""Raw CAN frames as ``can_msgs/msg/Frame`` log messages, and back."""

from __future__ import annotations

import math
from typing import Any

import can

from contract.messages import ros_time

SCHEMA = "can_msgs/msg/Frame"
MAX_STAMP_S = 9.2e9  # s: a log's stamps are int64 ns (year 2261)


def stamp_ns(timestamp: Any) -> int | None:
    """A frame's stamp (s) in ns; None where it is not a time a log can hold (NaN, inf,
    negative or beyond int64 ns: a corrupt log's or a driver's)."""
    try:
        t = float(timestamp)
    except (TypeError, ValueError):
        return None
    if not (math.isfinite(t) and 0.0 <= t < MAX_STAMP_S):
        return None
    return round(t * 1e9)


def frame_message(msg: can.Message, stamp_ns: int, frame_id: str = "") -> dict[str, Any]:
    """The ROS 2 can_msgs Frame dict of a python-can message (data padded to 8 bytes)."""
    data = bytes(msg.data)[:8]
    return {
        "header": {"stamp": ros_time(stamp_ns), "frame_id": frame_id},
        "id": int(msg.arbitration_id) & 0x1FFFFFFF,
        "is_rtr": bool(msg.is_remote_frame),
        "is_extended": bool(msg.is_extended_id),
        "is_error": bool(msg.is_error_frame),
        "dlc": min(int(msg.dlc), 255),
        "data": list(data.ljust(8, b"\0")),
    }


def message_from_frame(frame: Any) -> can.Message:
    """A python-can message from a decoded ``can_msgs/msg/Frame`` (attribute access);
    ValueError naming what is missing where ``frame`` is no Frame."""
    try:
        return _message_of(frame)
    except (AttributeError, TypeError) as exc:
        raise ValueError(f"not a {SCHEMA}: {exc}") from None


def _message_of(frame: Any) -> can.Message:
    stamp = int(frame.header.stamp.sec) + int(frame.header.stamp.nanosec) * 1e-9
    dlc = int(frame.dlc)
    return can.Message(
        timestamp=stamp,
        arbitration_id=int(frame.id),
        is_extended_id=bool(frame.is_extended),
        is_remote_frame=bool(frame.is_rtr),
        is_error_frame=bool(frame.is_error),
        dlc=dlc,
        data=b"" if frame.is_rtr else bytes(frame.data)[: min(dlc, 8)],
        check=False,
    )
