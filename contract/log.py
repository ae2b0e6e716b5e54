"""The log contract's reading side: MCAP logs -> the arrays a calibration needs.

Topics: ``sensor_msgs/msg/LaserScan`` scans, ``sensor_msgs/msg/JointState`` joints (wheels
cumulative in rad, steering in rad), ``geometry_msgs/msg/PoseStamped`` laser poses. Data
times are the messages' header stamps (int64 ns). Messages and their definitions are in
``contract.messages``, writing in ``contract.writer``, file handling in
``contract.mcap_reader``, one reader per message type in ``contract.readers``.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from contract.arrays import LogData, Scans
from contract.mcap_reader import LogError, iter_messages, log_files
from contract.readers import JointReader, PoseReader, ScanReader

if TYPE_CHECKING:
    from contract.robotfile import RobotFile

__all__ = ["LogError", "load_log", "read_log", "topic_messages"]


def read_log(
    path: str | Path | Sequence[str | Path],
    *,
    joint_names: tuple[str, ...],
    joints_topic: str = "/joint_states",
    scan_topic: str | None = "/scan",
    pose_topic: str | None = None,
    laser_topics: dict[str, str] | None = None,
) -> LogData:
    """Read the joints and the scans or laser poses a calibration needs.

    ``path`` is an MCAP file, a ROS 2 bag directory (its split files read as one log), or a
    list of files read in order (the agent's log segments). ``laser_topics`` (laser name
    -> topic, the robot file's [lasers]): each laser's scans, in ``LogData.lasers``.
    """
    if isinstance(path, str | Path):
        files, source = log_files(path), str(path)
    else:
        files = [f for p in path for f in log_files(p)]
        source = f"{len(files)} log files" if len(files) != 1 else str(files[0])
    if not files:
        raise LogError("no log files given")
    warnings: list[str] = []
    joints = JointReader(joints_topic, joint_names)
    scans = ScanReader(scan_topic) if scan_topic else None
    poses = PoseReader(pose_topic) if pose_topic else None
    readers: dict[str, Any] = {joints_topic: joints}
    if scans is not None:
        readers[scans.topic] = scans
    if poses is not None:
        readers[poses.topic] = poses
    lasers = {name: ScanReader(topic) for name, topic in (laser_topics or {}).items()}
    for reader in lasers.values():
        readers[reader.topic] = reader
    for topic, msg in iter_messages(files, list(readers), warnings):
        reader = readers[topic]
        try:
            reader.add(msg)
        except (AttributeError, TypeError, ValueError, IndexError) as exc:  # another type
            raise LogError(
                f"{source}: topic {topic}: message {reader.seen} is not a {reader.SCHEMA} "
                f"({type(exc).__name__}: {exc})"
            ) from None
    for topic, reader in readers.items():
        if reader.seen == 0:
            raise LogError(f"{source}: topic {topic} has no messages")
    return LogData(
        joints.finish(warnings, source),
        scans=scans.finish(warnings) if scans else None,
        poses=poses.finish(warnings) if poses else None,
        warnings=warnings,
        lasers=_laser_scans(lasers, warnings, source),
    )


def _laser_scans(
    readers: dict[str, ScanReader], warnings: list[str], source: str
) -> dict[str, Scans]:
    """Each laser's scans; a laser whose topic had messages but no usable scan is an error."""
    out = {}
    for name, reader in readers.items():
        scans = reader.finish(warnings)
        if scans is None:
            raise LogError(f"{source}: laser {name}'s topic {reader.topic} has no usable scans")
        out[name] = scans
    return out


def load_log(path: str | Path | Sequence[str | Path], spec: RobotFile) -> LogData:
    """Read the joints and scans (or laser poses) that the robot file ``spec`` names."""
    return read_log(
        path,
        joint_names=spec.joint_names(),
        joints_topic=spec.topics.joints,
        scan_topic=spec.topics.scan,
        pose_topic=spec.topics.laser_pose,
        laser_topics={name: laser.topic for name, laser in spec.lasers.items()} or None,
    )


def topic_messages(path: str | Path, topic: str) -> Iterator[Any]:
    """The decoded messages of one topic (for example raw CAN frames), in log order."""
    warnings: list[str] = []
    for _, msg in iter_messages(log_files(path), [topic], warnings):
        yield msg
