"""The virtual robot: a log's drive played in real time as the robot's sensors, on one clock.

One ``PlaybackClock`` (host time = t0 + (log time - log t0)) times both sensors, so a joint
sample and a scan with equal log stamps happen at the same host time:
- the CAN bus (a socketcand server on loopback): each ``/joint_states`` sample goes out as
  the robot's frames (the robot file's ``[can]`` layout and DBC, the reference one by
  default) at its playback time, stamped with it as a bus's receive stamp would be;
- the NAV350 (the fake sensor on loopback): its revolutions are the log's scans, each
  starting at its stamp's playback time (the first beam), answered as the real device
  answers them (the last completed revolution), ``timestampStart`` from its own ms clock.
Before and after the log the robot is parked (``hold``): the joints keep their first / last
value at the joint rate, the laser its first / last scan's ranges with fresh stamps.
Without ``hold`` both servers stop together one scan period after the log's end.
"""

from __future__ import annotations

import contextlib
import logging
import math
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from contract.arrays import JointSamples, Scans
from contract.log import read_log
from contract.robotfile import RobotFile
from drivers.can.config import CanConfig, load_dbc, parse_can_section
from drivers.can.fake import JointFrameEncoder
from drivers.can.socketcand import SocketcandServer
from drivers.nav350.fake import WRAP, FakeNav350
from drivers.nav350.scanfeed import FakeScan, ReplayFeed

log = logging.getLogger(__name__)

FAR = 1 << 40  # revolutions before the log: the schedule has no first one


@dataclass(frozen=True)
class PlaybackClock:
    """Log time -> host time (monotonic for waiting, epoch for stamps), one offset for all."""

    log_t0_ns: int
    mono_t0: float  # time.monotonic() at which log_t0 plays
    wall_t0_ns: int  # time.time_ns() at which log_t0 plays

    @classmethod
    def starting_at(cls, log_t0_ns: int, wall_s: float) -> PlaybackClock:
        """Log time ``log_t0_ns`` plays at epoch ``wall_s``."""
        mono, wall = time.monotonic(), time.time()
        return cls(log_t0_ns, mono + (wall_s - wall), round(wall_s * 1e9))

    def mono(self, log_ns: int | float) -> float:
        return self.mono_t0 + (log_ns - self.log_t0_ns) * 1e-9

    def wall_s(self, log_ns: int | float) -> float:
        return (self.wall_t0_ns + (log_ns - self.log_t0_ns)) * 1e-9


class LogSchedule:
    """The fake NAV350's revolutions at the log's scan stamps (``fake.Schedule``).

    Revolution k < n starts at scan k's playback time; before the log, and after it with
    ``hold``, they go on every ``period`` (without ``hold`` scan n - 1 is the last). The
    sensor's uint32 ms clock reads ``clock_start_ms`` at the log's t0 and runs
    ``drift_ppm`` fast.
    """

    first = -FAR

    def __init__(
        self,
        clock: PlaybackClock,
        stamps_ns: np.ndarray,
        period: float,
        clock_start_ms: int = 0,
        drift_ppm: float = 0.0,
        hold: bool = True,
    ) -> None:
        self.starts = np.array([clock.mono(int(s)) for s in stamps_ns], dtype=np.float64)
        self.last = None if hold else len(self.starts) - 1
        self.period = period
        self.sensor_t0 = clock.mono_t0
        self.clock_start_ms = clock_start_ms
        self.rate = 1.0 + drift_ppm * 1e-6

    def start(self, k: int) -> float:
        n = len(self.starts)
        if k < 0:
            return float(self.starts[0] + k * self.period)
        if k >= n:
            return float(self.starts[-1] + (k - n + 1) * self.period)
        return float(self.starts[k])

    def index_at(self, t: float) -> int:
        if t < self.starts[0]:
            return math.floor((t - self.starts[0]) / self.period)
        if t >= self.starts[-1]:
            return len(self.starts) - 1 + math.floor((t - self.starts[-1]) / self.period)
        return int(np.searchsorted(self.starts, t, side="right")) - 1

    def sensor_ms(self, k: int) -> int:
        ms = self.clock_start_ms + (self.start(k) - self.sensor_t0) * self.rate * 1000.0
        return round(ms) % WRAP


class HeldScans:
    """A ``ScanFeed`` of a log's scans by revolution; the first / last one outside the log."""

    def __init__(self, scans: Scans) -> None:
        self._replay = ReplayFeed(scans)
        self.count = self._replay.count
        self.start_angle_mdeg = self._replay.start_angle_mdeg
        self.angle_res_mdeg = self._replay.angle_res_mdeg

    def scan(self, k: int) -> FakeScan:
        return self._replay.scan(min(max(k, 0), self.count - 1))


def joint_slots(
    stamps_ns: np.ndarray, period_ns: int, from_ns: int, hold: bool
) -> Iterator[tuple[int, int]]:
    """(log time, sample index) of every joint sample to send from ``from_ns`` on.

    Before the log: the first sample every ``period_ns``; after it, with ``hold``, the last.
    """
    first, n = int(stamps_ns[0]), len(stamps_ns)
    if from_ns < first:
        for m in range((first - from_ns) // period_ns, 0, -1):
            yield first - m * period_ns, 0
    for j in range(int(np.searchsorted(stamps_ns, from_ns)), n):
        yield int(stamps_ns[j]), j
    m = 1
    while hold:
        yield int(stamps_ns[-1]) + m * period_ns, n - 1
        m += 1


class VirtualRobot:
    """Play a log as one robot: a fake NAV350 and a socketcand CAN bus on one clock."""

    def __init__(
        self,
        log_path: str | Path,
        spec: RobotFile,
        *,
        base_dir: str | Path | None = None,
        nav350_port: int = 0,
        can_port: int = 0,
        channel: str = "can0",
        framing: str = "cola-a",
        start_at: float | None = None,
        lead_s: float = 3.0,
        hold: bool = True,
        clock_start_ms: int = 0,
        drift_ppm: float = 0.0,
    ) -> None:
        missing = [r for r in ("wheel", "steering") if r not in spec.joints]
        if missing:
            raise ValueError(
                f"the virtual robot plays a wheel and a steering joint over CAN; model "
                f"{spec.model} has joints {sorted(spec.joints)}"
            )
        self.names = (spec.joints["wheel"], spec.joints["steering"])
        scan_topic = spec.topics.scan or "/scan"
        lasers = {name: laser.topic for name, laser in spec.lasers.items()}
        data = read_log(
            log_path, joint_names=self.names, joints_topic=spec.topics.joints,
            scan_topic=None if lasers else scan_topic, laser_topics=lasers or None,
        )
        # [lasers]: a NAV350 per laser, each its own scans; the first one's drive the timing
        self.laser_scans: dict[str, Scans] = dict(data.lasers)
        if not lasers and data.scans is not None:
            self.laser_scans = {"": data.scans}
        for name, scans in self.laser_scans.items():
            if len(scans.stamps_ns) < 2:
                raise ValueError(f"{log_path}: fewer than two scans on "
                                 f"{lasers.get(name, scan_topic)}")
        if not self.laser_scans:
            raise ValueError(f"{log_path}: fewer than two scans on {scan_topic}")
        self.joints: JointSamples = data.joints
        self.scans: Scans = next(iter(self.laser_scans.values()))
        self.config: CanConfig = parse_can_section(spec.sections.get("can", {}), base_dir)
        self.encoder = JointFrameEncoder(self.config, load_dbc(self.config))
        self.hold = hold
        self.framing = framing
        self.channel = channel
        self.nav350_port, self.can_port = nav350_port, can_port
        self.clock_start_ms, self.drift_ppm = clock_start_ms % WRAP, drift_ppm
        j, s = self.joints.stamps_ns, self.scans.stamps_ns
        self.log_t0_ns = int(min(j[0], s[0]))
        self.log_end_ns = int(max(j[-1], s[-1]))
        self.scan_period = float(np.median(np.diff(s))) * 1e-9
        self.joint_period_ns = int(np.median(np.diff(j))) if len(j) > 1 else 40_000_000
        self.start_at = time.time() + lead_s if start_at is None else float(start_at)
        self.clock = PlaybackClock.starting_at(self.log_t0_ns, self.start_at)
        self.nav350: FakeNav350 | None = None
        self.nav350s: dict[str, FakeNav350] = {}  # by laser name ("" for the one laser)
        self.bus: SocketcandServer | None = None
        self._stop = threading.Event()
        self._player: threading.Thread | None = None
        self.samples_sent = 0

    # ------------------------------------------------------------------ control

    def _fake(self, scans: Scans, port: int) -> FakeNav350:
        """A fake NAV350 playing ``scans`` at their stamps on the robot's clock."""
        period = float(np.median(np.diff(scans.stamps_ns))) * 1e-9
        schedule = LogSchedule(
            self.clock, scans.stamps_ns, period, self.clock_start_ms, self.drift_ppm, self.hold
        )
        return FakeNav350(HeldScans(scans), port=port, framing=self.framing,
                          rate_hz=1.0 / period, schedule=schedule)

    def start(self) -> VirtualRobot:
        self.bus = SocketcandServer("127.0.0.1", self.can_port, self.channel, keep_stamps=True)
        for k, (name, scans) in enumerate(self.laser_scans.items()):  # later ones: any port
            self.nav350s[name] = self._fake(scans, self.nav350_port if k == 0 else 0)
        self.nav350 = next(iter(self.nav350s.values()))
        try:
            for fake in self.nav350s.values():
                fake.start()
            self.bus.start()
        except OSError:
            self.bus.stop()
            for fake in self.nav350s.values():
                fake.stop()
            raise
        self._player = threading.Thread(target=self._play, name="virtual-robot-can", daemon=True)
        self._player.start()
        return self

    def stop(self) -> None:
        """Stop both sensors together."""
        self._stop.set()
        if self._player is not None:
            self._player.join(timeout=5.0)
        for fake in self.nav350s.values():
            fake.stop()
        if self.bus is not None:
            with contextlib.suppress(OSError):
                self.bus.stop()

    def __enter__(self) -> VirtualRobot:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def end_at(self) -> float:
        """Epoch s at which the log's last message plays."""
        return self.clock.wall_s(self.log_end_ns)

    def wait(self, stop: threading.Event) -> None:
        """Until ``stop`` is set; without ``hold`` also until the log has played out: its
        last joint sample sent, its last scan answered (a period after its first beam)."""
        last_scan = self.clock.mono(int(self.scans.stamps_ns[-1])) + self.scan_period
        end = max(self.clock.mono(self.log_end_ns), last_scan) + 0.1
        while not stop.is_set():
            left = end - time.monotonic()
            if not self.hold and left <= 0:
                break
            stop.wait(0.5 if self.hold else min(max(left, 0.0), 0.5))

    def info(self) -> dict[str, Any]:
        """What a client needs (the ready file): addresses and when the drive plays."""
        assert self.nav350 is not None and self.bus is not None, "start() first"
        return {
            "nav350_host": "127.0.0.1",
            "nav350_port": self.nav350.port,
            "framing": self.framing,
            "can_interface": "socketcand",
            "can_host": "127.0.0.1",
            "can_port": self.bus.port,
            "can_channel": self.channel,
            "start_at": self.start_at,
            "end_at": self.end_at,
            "log_t0_ns": self.log_t0_ns,
            "log_end_ns": self.log_end_ns,
            "hold": self.hold,
            "scans": len(self.scans.stamps_ns),
            "joint_samples": len(self.joints.stamps_ns),
            **({"nav350_ports": {n: f.port for n, f in self.nav350s.items()}}
               if "" not in self.nav350s else {}),
        }

    # ------------------------------------------------------------------ CAN playback

    def _play(self) -> None:
        """Each joint sample's frames at its playback time, stamped with it."""
        assert self.bus is not None
        pos = self.joints.positions
        now_log = self.log_t0_ns + round((time.monotonic() - self.clock.mono_t0) * 1e9)
        slots = joint_slots(self.joints.stamps_ns, self.joint_period_ns, now_log, self.hold)
        for log_ns, j in slots:
            delay = self.clock.mono(log_ns) - time.monotonic()
            if delay > 0 and self._stop.wait(delay):
                return
            if self._stop.is_set():
                return
            stamp = self.clock.wall_s(log_ns)
            for msg in self.encoder.frames(float(pos[j, 0]), float(pos[j, 1]), stamp):
                self.bus.send(msg)
            self.samples_sent += 1
