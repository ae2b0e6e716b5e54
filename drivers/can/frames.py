"""Raw CAN frames as ``can_msgs/msg/Frame`` log messages, and back."""

from __future__ import annotations

from typing import Any

import can

from contract.messages import ros_time

SCHEMA = "can_msgs/msg/Frame"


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
    """A python-can message from a decoded ``can_msgs/msg/Frame`` (attribute access)."""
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
