"""NAV350 answers in SI units and the ROS convention, and from there to the log contract.

NAV350 angles run 0..360000 mdeg; ROS angles are those minus 180 deg, so a scan starting
at 0 mdeg has ``angle_min = -pi`` and the laser frame is the NAV350's own frame turned by
180 deg. The pose's yaw gets the same shift, so ``/laser_pose`` is the pose of the frame
``/scan`` is measured in. Ranges: mm, 0 = no return (inf in ROS).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from contract.messages import laser_scan_message, pose_stamped_message
from contract.se2 import wrap
from drivers.nav350.config import Nav350Config
from drivers.nav350.telegrams import Channel, PoseData
from drivers.source import LogMessage

SCAN_SCHEMA = "sensor_msgs/msg/LaserScan"
POSE_SCHEMA = "geometry_msgs/msg/PoseStamped"
ROS_SHIFT = -math.pi  # ROS angle = NAV350 angle + ROS_SHIFT


def ros_angle(mdeg: int | float) -> float:
    """A NAV350 angle (mdeg) as a ROS angle (rad, not wrapped)."""
    return math.radians(mdeg / 1000.0) + ROS_SHIFT


def nav_mdeg(angle: float) -> int:
    """A ROS angle (rad) as a NAV350 angle in mdeg, 0..359999."""
    return round(math.degrees(angle - ROS_SHIFT) * 1000.0) % 360000


@dataclass(frozen=True)
class SensorPose:
    """The NAV350's own pose estimate (m, rad, ROS convention) when it reported one."""

    x: float
    y: float
    yaw: float
    nav_mode: int | None
    n_reflectors: int | None
    mean_dev: int | None  # mm, as the sensor reports it
    sensor_ms: int | None
    stamp_ns: int


@dataclass(frozen=True)
class ReflectorObs:
    """A reflector in one answer: map position (m) and/or range (m) and bearing (rad)."""

    x: float | None
    y: float | None
    range: float | None
    bearing: float | None
    global_id: int | None
    quality: int | None


@dataclass(eq=False)
class Nav350Scan:
    """One ``mNPOSGetData`` answer: the scan in SI units and ROS angles, pose, reflectors."""

    stamp_ns: int  # host time of the first beam (mapped from the sensor clock)
    host_ns: int  # host time the answer arrived
    sensor_ms: int  # the sensor's timestampStart, raw uint32
    ranges: np.ndarray  # float32 m, inf = no return
    angle_min: float
    angle_increment: float
    time_increment: float
    scan_time: float
    intensities: np.ndarray | None = None
    pose: SensorPose | None = None
    reflectors: list[ReflectorObs] = field(default_factory=list)
    error_code: int = 0

    @property
    def angles(self) -> np.ndarray:
        return self.angle_min + self.angle_increment * np.arange(len(self.ranges))

    @property
    def beam_times_ns(self) -> np.ndarray:
        """Host time of each beam."""
        return self.stamp_ns + np.round(
            np.arange(len(self.ranges)) * self.time_increment * 1e9
        ).astype(np.int64)


def ranges_m(channel: Channel) -> np.ndarray:
    """DIST1 values in m (float32); a raw 0 is no return (inf)."""
    raw = channel.values
    mm = raw.astype(np.float64)
    if channel.scale != 1.0 or channel.offset != 0.0:
        mm = mm * channel.scale + channel.offset
    out = (mm / 1000.0).astype(np.float32)
    out[raw == 0] = np.inf
    return out


def ranges_mm(ranges: np.ndarray) -> np.ndarray:
    """Ranges in m (inf / nan / out of u32 = no return) as NAV350 DIST1 values (uint32)."""
    r = np.asarray(ranges, dtype=np.float64)
    mm = np.round(r * 1000.0)
    ok = np.isfinite(mm) & (mm > 0) & (mm < 2.0**32)
    return np.where(ok, mm, 0).astype(np.uint32)


def reflectors(data: PoseData) -> list[ReflectorObs]:
    out = []
    for r in data.reflectors:
        out.append(
            ReflectorObs(
                x=r.cart[0] / 1000.0 if r.cart else None,
                y=r.cart[1] / 1000.0 if r.cart else None,
                range=r.polar[0] / 1000.0 if r.polar else None,
                bearing=float(wrap(ros_angle(r.polar[1]))) if r.polar else None,
                global_id=r.opt.global_id if r.opt else None,
                quality=r.opt.quality if r.opt else None,
            )
        )
    return out


def sensor_pose(data: PoseData, stamp_ns: int) -> SensorPose | None:
    """The pose of an answer in m/rad (ROS yaw), or None when it is not valid."""
    p = data.pose
    if p is None or data.error_code != 0:
        return None
    opt = p.opt
    return SensorPose(
        x=p.x_mm / 1000.0,
        y=p.y_mm / 1000.0,
        yaw=float(wrap(ros_angle(p.phi_mdeg))),
        nav_mode=opt.nav_mode if opt else None,
        n_reflectors=opt.n_used_reflectors if opt else None,
        mean_dev=opt.mean_dev if opt else None,
        sensor_ms=opt.timestamp_ms if opt else None,
        stamp_ns=stamp_ns,
    )


SCAN_FIELDS = ("angle_min", "angle_increment", "time_increment", "scan_time", "intensities")
CONFIG_FIELDS = ("range_min", "range_max", "frame_id")


def scan_message(scan: Nav350Scan, cfg: Nav350Config) -> dict:
    """A LaserScan of one revolution: its geometry from the scan, limits and frame from cfg."""
    return laser_scan_message(
        scan.stamp_ns,
        scan.ranges,
        **{k: getattr(scan, k) for k in SCAN_FIELDS},
        **{k: getattr(cfg, k) for k in CONFIG_FIELDS},
    )


def pose_message(pose: SensorPose, cfg: Nav350Config) -> dict:
    return pose_stamped_message(pose.stamp_ns, pose.x, pose.y, pose.yaw, cfg.pose_frame_id)


def log_messages(
    scan: Nav350Scan, cfg: Nav350Config, scan_topic: str = "/scan", pose_topic: str | None = None
) -> list[LogMessage]:
    """The contract messages of one answer: the LaserScan, and the PoseStamped when valid."""
    out = [LogMessage(scan_topic, SCAN_SCHEMA, scan_message(scan, cfg), scan.stamp_ns)]
    if pose_topic and scan.pose is not None:
        pose = scan.pose
        out.append(LogMessage(pose_topic, POSE_SCHEMA, pose_message(pose, cfg), pose.stamp_ns))
    return out
