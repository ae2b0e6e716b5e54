"""Test helpers for the agent: a simulated drive, and a Source that replays a log's messages.

The replay source hands the daemon a log's joints and scans as the drivers would (log
contract messages), faster than real time, so the daemon's logic is tested in seconds.
End-to-end tests use the real drivers and fakes in separate processes instead.
"""

from __future__ import annotations

import time
from pathlib import Path

from contract.log import load_log
from contract.messages import joint_state_message, laser_scan_message
from contract.robotfile import RobotFile
from drivers.sim import drive as legs
from drivers.source import LogMessage


def rig_drive(seed: int = 3, manoeuvre: bool = True) -> legs.Drive:
    """A short ordinary route, then (optionally) the calibration manoeuvre, cw."""
    route = legs.ordinary_route(seed, legs=3, max_speed=0.5)
    if not manoeuvre:
        return route.then(legs.Stop(1.0), *legs.ordinary_route(seed + 1, legs=6).legs)
    return route.then(legs.Stop(1.0), *legs.calibration_legs(2.5, 0.7, 1.3, 0.3, "cw"))


def log_messages(path: Path, spec: RobotFile) -> list[LogMessage]:
    """Every joint sample and scan of a log as driver messages, in stamp order."""
    log = load_log(path, spec)
    names = list(spec.joint_names())
    out = [
        LogMessage(
            spec.topics.joints,
            "sensor_msgs/msg/JointState",
            joint_state_message(int(t), names, list(q)),
            int(t),
        )
        for t, q in zip(log.joints.stamps_ns, log.joints.positions, strict=True)
    ]
    sc = log.scans
    assert sc is not None
    for t, r in zip(sc.stamps_ns, sc.ranges, strict=True):
        msg = laser_scan_message(
            int(t),
            r,
            angle_min=sc.angle_min,
            angle_increment=sc.angle_increment,
            time_increment=sc.time_increment,
            scan_time=0.125,
            range_min=sc.range_min,
            range_max=sc.range_max,
        )
        topic = spec.topics.scan or "/scan"
        out.append(LogMessage(topic, "sensor_msgs/msg/LaserScan", msg, int(t)))
    out.sort(key=lambda m: m.stamp_ns)
    return out


class ReplaySource:
    """A ``drivers.source.Source`` handing out ``batch`` messages per read, then nothing."""

    name = "replay"

    def __init__(self, messages: list[LogMessage], batch: int = 200) -> None:
        self.messages = messages
        self.batch = batch
        self.i = 0

    def start(self) -> None:
        pass

    def stop(self) -> None:
        pass

    @property
    def done(self) -> bool:
        return self.i >= len(self.messages)

    def stats(self) -> dict[str, int]:
        return {"sent": self.i}

    def read(self, timeout: float) -> list[LogMessage]:
        out = self.messages[self.i : self.i + self.batch]
        self.i += len(out)
        if not out:
            time.sleep(timeout)
        return out
