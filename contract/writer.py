"""Write log-contract messages to an MCAP file (zstd chunks, embedded ROS 2 definitions)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import IO, Any

import numpy as np
from mcap.writer import CompressionType
from mcap_ros2.writer import Writer

from contract.messages import (
    joint_state_message,
    laser_scan_message,
    pose_stamped_message,
    schema_text,
)


class LogWriter:
    """Write contract messages to an MCAP file (zstd chunks); use as a context manager."""

    def __init__(
        self,
        target: str | Path | IO[bytes],
        chunk_size: int = 1 << 20,
        compression: CompressionType = CompressionType.ZSTD,
    ) -> None:
        self._own = isinstance(target, str | os.PathLike)
        if isinstance(target, str | os.PathLike):
            self._file: IO[bytes] = open(target, "wb")  # noqa: SIM115 - closed by close()
        else:
            self._file = target
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=compression)
        self._schemas: dict[str, Any] = {}

    def schema(self, name: str) -> Any:
        if name not in self._schemas:
            self._schemas[name] = self._writer.register_msgdef(name, schema_text(name))
        return self._schemas[name]

    def write(self, topic: str, schema_name: str, message: dict[str, Any], stamp: int) -> None:
        """Write one message (a dict in the ROS 2 layout) logged at ``stamp`` ns."""
        self._writer.write_message(
            topic, self.schema(schema_name), message, log_time=stamp, publish_time=stamp
        )

    def joint_state(self, topic: str, stamp: int, names: list[str], positions: list[float]) -> None:
        self.write(
            topic, "sensor_msgs/msg/JointState", joint_state_message(stamp, names, positions), stamp
        )

    def laser_scan(self, topic: str, stamp: int, ranges: np.ndarray, **fields: Any) -> None:
        """Write a LaserScan; ``fields`` are those of :func:`laser_scan_message`."""
        message = laser_scan_message(stamp, ranges, **fields)
        self.write(topic, "sensor_msgs/msg/LaserScan", message, stamp)

    def pose_stamped(
        self, topic: str, stamp: int, x: float, y: float, yaw: float, frame_id: str = "map"
    ) -> None:
        message = pose_stamped_message(stamp, x, y, yaw, frame_id)
        self.write(topic, "geometry_msgs/msg/PoseStamped", message, stamp)

    def flush(self) -> None:
        """Close the open chunk and hand it to the OS: a crash loses at most what came after.

        mcap >= 1.6's ``Writer.flush`` closes the chunk; mcap_ros2's Writer does not expose
        it, so its inner writer is called (an AttributeError on an older mcap, never a
        silent no-op). This does not fsync: the caller who owns the file does.
        """
        self._writer._writer.flush()  # type: ignore[no-untyped-call]
        self._file.flush()

    def close(self) -> None:
        self._writer.finish()  # type: ignore[no-untyped-call]
        if self._own:
            self._file.close()

    def __enter__(self) -> LogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
