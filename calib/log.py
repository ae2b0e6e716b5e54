"""The log contract: ROS 2 messages in MCAP, read into arrays and written back.

Every selfcal tool reads and writes logs through this module, so the contract lives in one
place. Topics: ``sensor_msgs/msg/LaserScan`` scans, ``sensor_msgs/msg/JointState`` joints
(wheels cumulative in rad, steering in rad), ``geometry_msgs/msg/PoseStamped`` laser poses.
Data times are the messages' header stamps (int64 nanoseconds).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory
from mcap_ros2.writer import Writer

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


class LogError(ValueError):
    """A log that cannot be used as asked: the message names file, topic or field."""


def schema_text(name: str) -> str:
    """The full ROS 2 message definition of ``name`` with its dependencies embedded."""
    main, deps = SCHEMAS[name]
    parts = [main]
    for dep in deps:
        parts.append(f"{SEPARATOR}\nMSG: {dep}\n{_DEPENDENCIES[dep]}")
    return "\n".join(parts)


# ---------------------------------------------------------------------------- arrays


@dataclass(frozen=True)
class JointSamples:
    """Joint positions over time: ``positions[k, j]`` is joint ``names[j]`` at ``stamps_ns[k]``."""

    stamps_ns: np.ndarray
    names: tuple[str, ...]
    positions: np.ndarray


@dataclass(frozen=True)
class Scans:
    """Laser scans of one fixed beam layout; ``ranges`` (M, B) in m, no return = inf."""

    stamps_ns: np.ndarray
    angle_min: float
    angle_increment: float
    time_increment: float
    range_min: float
    range_max: float
    ranges: np.ndarray
    frame_id: str = "laser"

    @property
    def angles(self) -> np.ndarray:
        return self.angle_min + self.angle_increment * np.arange(self.ranges.shape[1])


@dataclass(frozen=True)
class PoseStream:
    """The laser's own pose in a fixed frame: x, y (m), yaw (rad) at ``stamps_ns``."""

    stamps_ns: np.ndarray
    poses: np.ndarray  # (N, 3)


@dataclass
class LogData:
    """What a calibration needs from a log, plus what was dropped while reading it."""

    joints: JointSamples
    scans: Scans | None = None
    poses: PoseStream | None = None
    warnings: list[str] = field(default_factory=list)


# ---------------------------------------------------------------------------- reading


def stamp_ns(header: Any) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def yaw_of(q: Any) -> float:
    """Yaw of a quaternion (rotation about z; roll and pitch are ignored)."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _iter_decoded(path: Path, topics: list[str], warnings: list[str]) -> Iterator[tuple[str, Any]]:
    """Yield (topic, decoded message); a truncated file yields what it can and warns."""
    factory = DecoderFactory()
    decoders: dict[int, Any] = {}
    count = 0
    try:
        with open(path, "rb") as f:
            try:
                reader = make_reader(f, decoder_factories=[factory])
                for _, channel, _, msg in reader.iter_decoded_messages(topics=topics):
                    count += 1
                    yield channel.topic, msg
                return
            except (McapError, EOFError, ValueError, OSError, struct.error) as exc:
                if count:
                    raise LogError(f"{path}: unreadable after {count} messages: {exc}") from exc
                first_error = exc
            f.seek(0)
            salvaged = 0
            schemas: dict[int, Schema] = {}
            channels: dict[int, Channel] = {}
            try:
                for record in StreamReader(f).records:
                    if isinstance(record, Schema):
                        schemas[record.id] = record
                    elif isinstance(record, Channel):
                        channels[record.id] = record
                    elif isinstance(record, Message):
                        channel = channels.get(record.channel_id)
                        if channel is None or channel.topic not in topics:
                            continue
                        decoder = decoders.get(channel.id)
                        if decoder is None:
                            decoder = factory.decoder_for(
                                channel.message_encoding, schemas.get(channel.schema_id)
                            )
                            if decoder is None:
                                raise LogError(f"{path}: topic {channel.topic}: cannot decode")
                            decoders[channel.id] = decoder
                        msg = decoder(record.data)
                        salvaged += 1
                        yield channel.topic, msg
            except LogError:
                raise
            except Exception as exc:  # noqa: BLE001 - any damage ends the salvage
                if not salvaged:
                    raise LogError(f"{path}: not a readable MCAP file ({first_error})") from exc
            warnings.append(
                f"{path.name}: log is truncated or damaged ({first_error}); "
                f"salvaged {salvaged} messages"
            )
    except FileNotFoundError as exc:
        raise LogError(f"{path}: no such file") from exc


def monotonic_mask(stamps: np.ndarray) -> np.ndarray:
    """True for samples whose stamp is later than every earlier kept one."""
    if stamps.size == 0:
        return np.zeros(0, dtype=bool)
    running = np.maximum.accumulate(stamps)
    keep = np.ones(stamps.size, dtype=bool)
    keep[1:] = stamps[1:] > running[:-1]
    return keep


def _drop_backwards(what: str, stamps: np.ndarray, warnings: list[str]) -> np.ndarray:
    keep = monotonic_mask(stamps)
    dropped = int(np.count_nonzero(~keep))
    if dropped:
        warnings.append(f"{what}: dropped {dropped} samples whose stamp went backwards")
    return keep


def read_log(
    path: str | Path,
    *,
    joint_names: tuple[str, ...],
    joints_topic: str = "/joint_states",
    scan_topic: str | None = "/scan",
    pose_topic: str | None = None,
) -> LogData:
    """Read the joints and the scans or laser poses a calibration needs from an MCAP log."""
    path = Path(path)
    warnings: list[str] = []
    topics = [t for t in (joints_topic, scan_topic, pose_topic) if t]
    seen: dict[str, int] = {t: 0 for t in topics}
    seen_names: set[str] = set()
    j_stamps: list[int] = []
    j_pos: list[list[float]] = []
    s_stamps: list[int] = []
    s_ranges: list[np.ndarray] = []
    s_layout: tuple[float, ...] | None = None
    s_geometry = (0.0, 0.0, 0.0)
    s_limits = (0.0, math.inf)
    s_frame = "laser"
    p_stamps: list[int] = []
    p_poses: list[tuple[float, float, float]] = []
    layout_mismatch = 0
    for topic, msg in _iter_decoded(path, topics, warnings):
        seen[topic] += 1
        if topic == joints_topic:
            names = list(msg.name)
            seen_names.update(names)
            try:
                idx = [names.index(n) for n in joint_names]
                j_pos.append([float(msg.position[i]) for i in idx])
            except (ValueError, IndexError):
                continue
            j_stamps.append(stamp_ns(msg.header))
        elif topic == scan_topic:
            layout = (
                round(float(msg.angle_min), 7),
                round(float(msg.angle_increment), 9),
                float(msg.time_increment),
                len(msg.ranges),
            )
            if s_layout is None:
                s_layout = layout  # rounded: a key to compare later scans' layouts by
                s_geometry = (
                    float(msg.angle_min),
                    float(msg.angle_increment),
                    float(msg.time_increment),
                )
                s_limits = (float(msg.range_min), float(msg.range_max))
                s_frame = msg.header.frame_id or "laser"
            elif layout != s_layout:
                layout_mismatch += 1
                continue
            s_stamps.append(stamp_ns(msg.header))
            s_ranges.append(np.asarray(msg.ranges, dtype=np.float32))
        elif topic == pose_topic:
            p = msg.pose
            p_stamps.append(stamp_ns(msg.header))
            p_poses.append((float(p.position.x), float(p.position.y), yaw_of(p.orientation)))
    for topic, n in seen.items():
        if n == 0:
            raise LogError(f"{path}: topic {topic} has no messages")
    if not j_stamps:
        missing = [n for n in joint_names if n not in seen_names]
        raise LogError(
            f"{path}: joint(s) {missing} not found in {joints_topic}; "
            f"names in the log: {sorted(seen_names)}"
        )
    if len(j_stamps) < seen[joints_topic]:
        warnings.append(
            f"{joints_topic}: {seen[joints_topic] - len(j_stamps)} messages lack the joints "
            f"{list(joint_names)} and were skipped"
        )
    if layout_mismatch:
        warnings.append(f"{scan_topic}: skipped {layout_mismatch} scans with another beam layout")

    js = np.asarray(j_stamps, dtype=np.int64)
    jp = np.asarray(j_pos, dtype=np.float64).reshape(len(j_stamps), len(joint_names))
    finite = np.all(np.isfinite(jp), axis=1)
    if not finite.all():
        warnings.append(f"{joints_topic}: dropped {int((~finite).sum())} samples with NaN/inf")
        js, jp = js[finite], jp[finite]
    keep = _drop_backwards(joints_topic, js, warnings)
    data = LogData(JointSamples(js[keep], tuple(joint_names), jp[keep]), warnings=warnings)

    if scan_topic and s_layout is not None:
        ss = np.asarray(s_stamps, dtype=np.int64)
        keep = _drop_backwards(scan_topic, ss, warnings)
        ranges = np.vstack(s_ranges)[keep]
        lo, hi = s_limits
        bad = ~np.isfinite(ranges) | (ranges < lo) | (ranges > hi)
        ranges[bad] = np.inf
        data.scans = Scans(
            stamps_ns=ss[keep],
            angle_min=s_geometry[0],
            angle_increment=s_geometry[1],
            time_increment=s_geometry[2],
            range_min=lo,
            range_max=hi,
            ranges=ranges,
            frame_id=s_frame,
        )
    if pose_topic:
        ps = np.asarray(p_stamps, dtype=np.int64)
        pp = np.asarray(p_poses, dtype=np.float64).reshape(-1, 3)
        finite = np.all(np.isfinite(pp), axis=1)
        if not finite.all():
            warnings.append(f"{pose_topic}: dropped {int((~finite).sum())} poses with NaN/inf")
            ps, pp = ps[finite], pp[finite]
        keep = _drop_backwards(pose_topic, ps, warnings)
        data.poses = PoseStream(ps[keep], pp[keep])
    return data


# ---------------------------------------------------------------------------- writing


def ros_time(ns: int) -> dict[str, int]:
    return {"sec": int(ns // 1_000_000_000), "nanosec": int(ns % 1_000_000_000)}


def quaternion_z(yaw: float) -> dict[str, float]:
    return {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2.0), "w": math.cos(yaw / 2.0)}


def joint_state_message(stamp: int, names: list[str], positions: list[float]) -> dict:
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
) -> dict:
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


def pose_stamped_message(stamp: int, x: float, y: float, yaw: float, frame_id: str = "map") -> dict:
    """A ``geometry_msgs/msg/PoseStamped`` dict of a planar pose (m, rad)."""
    return {
        "header": {"stamp": ros_time(stamp), "frame_id": frame_id},
        "pose": {
            "position": {"x": float(x), "y": float(y), "z": 0.0},
            "orientation": quaternion_z(float(yaw)),
        },
    }


class LogWriter:
    """Write contract messages to an MCAP file (zstd chunks); use as a context manager."""

    def __init__(self, target: str | Path | IO[bytes], chunk_size: int = 1 << 20) -> None:
        self._own = not hasattr(target, "write")
        self._file: IO[bytes] = open(target, "wb") if self._own else target  # type: ignore[arg-type]  # noqa: SIM115
        self._writer = Writer(self._file, chunk_size=chunk_size)
        self._schemas: dict[str, Any] = {}

    def schema(self, name: str) -> Any:
        if name not in self._schemas:
            self._schemas[name] = self._writer.register_msgdef(name, schema_text(name))
        return self._schemas[name]

    def write(self, topic: str, schema_name: str, message: dict, stamp: int) -> None:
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
        """Close the open chunk so a crash loses at most what came after."""
        flush = getattr(self._writer, "_writer", None)
        if flush is not None and hasattr(flush, "flush"):
            flush.flush()
        self._file.flush()

    def close(self) -> None:
        self._writer.finish()
        if self._own:
            self._file.close()

    def __enter__(self) -> LogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
