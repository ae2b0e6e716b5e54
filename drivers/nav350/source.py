"""``Nav350Source``: the NAV350 client on a background thread, as a ``drivers.source.Source``."""

from __future__ import annotations

from contract.robotfile import RobotFile, RobotFileError
from drivers.nav350.client import Nav350Client
from drivers.nav350.config import Nav350Config
from drivers.nav350.convert import Nav350Scan, log_messages
from drivers.source import ThreadedSource

MAX_QUEUED = 2000  # messages kept for a reader that is late; the oldest go first


class Nav350Source(ThreadedSource):
    """LaserScan on ``scan_topic`` and, when valid, PoseStamped on ``pose_topic``."""

    name = "nav350"

    def __init__(
        self,
        config: Nav350Config,
        *,
        scan_topic: str = "/scan",
        pose_topic: str | None = "/laser_pose",
        max_queued: int = MAX_QUEUED,
    ) -> None:
        super().__init__(max_queue=max_queued)
        self.config = config
        self.scan_topic = scan_topic
        self.pose_topic = pose_topic
        self.client = Nav350Client(config)
        self.last_scan: Nav350Scan | None = None

    def run_once(self) -> None:
        """The client's scans into the queue until it stops (it reconnects by itself)."""
        for scan in self.client.scans():
            self.push(log_messages(scan, self.config, self.scan_topic, self.pose_topic))
            self.last_scan = scan
        if self.client.stopping:  # stopped from outside stop(): end the thread too
            self._stop.set()

    def on_stop(self) -> None:
        """Standby and close (the client does it as its scans end)."""
        self.client.stop()

    def source_stats(self) -> dict[str, int]:
        return self.client.stats()


def sources_from_robot(spec: RobotFile) -> list[Nav350Source]:
    """One source per NAV350: ``[nav350]`` on ``[topics]``, or each ``[nav350.<laser>]`` on
    its laser's topic (its pose on ``<topic>_pose``, frame_id the laser's unless given)."""
    if not isinstance(spec.nav350, dict):
        return [source_from_robot(spec)]
    out = []
    for name, config in spec.nav350.items():
        laser = spec.lasers[name]
        raw = spec.sections.get("nav350", {}).get(name, {})
        if "frame_id" not in raw:
            config = config.model_copy(update={"frame_id": laser.frame_id or name})
        source = Nav350Source(config, scan_topic=laser.topic, pose_topic=f"{laser.topic}_pose")
        source.name = f"nav350.{name}"
        out.append(source)
    return out


def source_from_robot(spec: RobotFile) -> Nav350Source:
    """The NAV350 source of a robot file's validated ``[nav350]`` section and ``[topics]``."""
    if spec.nav350 is None:
        raise RobotFileError("[nav350] section is required to record the NAV350")
    return Nav350Source(
        spec.nav350,
        scan_topic=spec.topics.scan or "/scan",
        pose_topic=spec.topics.laser_pose or "/laser_pose",
    )
