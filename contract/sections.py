"""Typed values of the robot file's driver and agent sections (SI units, radians, Paths).

Plain frozen dataclasses, filled by ``contract.robotcheck`` when the file is loaded; the
drivers, the engine and the daemon read them from ``RobotSpec`` and validate nothing.
Defaults of ``[can]`` describe the reference tricycle (``drivers/can/reference.dbc``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from contract.watchspec import WatchSpec

ANGLE_UNITS = {"deg": math.pi / 180.0, "rad": 1.0}
DEFAULT_BUS: dict[str, Any] = {"interface": "socketcan", "channel": "can0", "bitrate": 500_000}


# [calibration] pairing strategies (calib.pairs.STRATEGIES; a test keeps them equal).
PAIRINGS = ("consecutive", "first", "mixed")

@dataclass(frozen=True)
class CounterSignal:
    """A cumulative wheel encoder: a raw counter signal, wrapping at ``counter_bits`` bits."""

    message: str = "TractionTPDO1"
    signal: str = "PositionActual"
    counts_per_rev: float = 8192.0  # per motor revolution
    gear_ratio: float = 20.0  # motor revolutions per wheel revolution
    counter_bits: int | None = None  # None: the DBC signal's length
    kind = "counter"

    @property
    def rad_per_count(self) -> float:
        return 2.0 * math.pi / (self.counts_per_rev * self.gear_ratio)


@dataclass(frozen=True)
class AngleSignal:
    """An angle: the DBC's physical value in ``unit``, times ``scale``; optional status."""

    message: str = "SteeringTPDO1"
    signal: str = "SteeringAngle"
    unit: str = "deg"
    scale: float = 1.0  # e.g. -1 for a sensor counting the other way
    status_signal: str | None = "SteeringStatus"
    status_ok: int = 0
    kind = "angle"

    @property
    def rad_per_unit(self) -> float:
        return ANGLE_UNITS[self.unit] * self.scale


JointSignal = CounterSignal | AngleSignal


def _reference_joints() -> dict[str, JointSignal]:
    return {"wheel": CounterSignal(), "steering": AngleSignal()}


@dataclass(frozen=True)
class CanSpec:
    """``[can]``: python-can Bus arguments, the DBC, and one signal per joint role."""

    bus: dict[str, Any] = field(default_factory=lambda: dict(DEFAULT_BUS))
    dbc: Path | None = None  # None: the driver's reference DBC
    joints: dict[str, JointSignal] = field(default_factory=_reference_joints)
    policy: str = "pair"  # "pair" (all joints fresh within max_skew) or a joint role
    max_skew: float = 0.02  # s: readings this close make one sample
    max_age: float = 0.2  # s: a joint older than this is stale
    frames_topic: str | None = "/can/frames"

    @property
    def roles(self) -> tuple[str, ...]:
        return tuple(self.joints)

    @property
    def wheel(self) -> CounterSignal:
        """The tricycle's wheel counter (role ``wheel``)."""
        return self.joints["wheel"]  # type: ignore[return-value]

    @property
    def steering(self) -> AngleSignal:
        """The tricycle's steering angle (role ``steering``)."""
        return self.joints["steering"]  # type: ignore[return-value]

    def with_bus(self, **kwargs: Any) -> CanSpec:
        return replace(self, bus={**self.bus, **kwargs})


DEFAULT_PORTS = {"cola-a": 2111, "cola-b": 2112}
DEFAULT_PASSWORD = 0xF4724744


@dataclass(frozen=True)
class Nav350Config:
    """``[nav350]``: how to reach and drive one NAV350 (times in s, lengths in m)."""

    host: str
    port: int = 2111
    framing: str = "cola-a"
    access_level: int = 3
    password: int = DEFAULT_PASSWORD
    layer: int = 0
    frame_id: str = "laser"
    pose_frame_id: str = "map"
    connect_timeout: float = 3.0
    reply_timeout: float = 5.0
    startup_timeout: float = 10.0
    backoff_initial: float = 0.1
    backoff_max: float = 1.0
    scan_rate: float = 8.0
    range_min: float = 0.05
    range_max: float = 250.0
    max_frame_bytes: int = 1 << 16

    @property
    def scan_period(self) -> float:
        return 1.0 / self.scan_rate


@dataclass(frozen=True)
class DetectorSpec:
    """``[agent.detector]``: when a drive counts as the calibration manoeuvre."""

    max_speed: float = 0.4  # m/s, mean speed of any chunk
    min_turns: float = 1.0  # turns (of 2 pi) per half, on average over the two halves
    min_travel: float = 10.0  # m over the whole manoeuvre
    min_radius_ratio: float = 2.0  # radius of the first / last eighth of a half's turn
    min_steady_change: float = 0.03  # the radius changes by this fraction every eighth
    radius_tolerance: float = 0.2  # a chunk may go against the trend by this fraction
    max_radius: float = 8.0  # m; straighter than this is not turning
    min_radius: float = 0.2  # m; tighter than this is turning on the spot
    max_pause: float = 2.0  # s standing still (or without samples) inside the manoeuvre
    max_reversal_travel: float = 2.0  # m between the halves while the steering swings over
    chunk_length: float = 0.2  # m of travel per radius estimate
    chunk_angle: float = 0.5  # rad of turn per radius estimate at most


@dataclass(frozen=True)
class GatesSpec:
    """``[agent.gates]``: when a calibration result is accepted."""

    max_rejected_fraction: float = 0.3
    max_sigma: dict[str, float] = field(default_factory=dict)  # parameter -> SI (rad)
    min_cost_reduction: float = 0.0  # final cost must not exceed initial minus this share
    max_jump_sigma: float = 6.0
    min_cost_gain_for_jump: float = 0.5


@dataclass(frozen=True)
class AgentSpec:
    """``[agent]``: the daemon's directories, recording, triggers, worker and gates."""

    state_dir: Path = Path("/var/lib/selfcal")
    log_dir: Path = Path("/var/lib/selfcal/logs")
    disk_budget_mb: float = 2000.0
    segment_s: float = 60.0
    flush_s: float = 1.0
    calibrate_on_startup: bool = False
    window_margin_s: float = 5.0
    max_request_s: float = 1800.0  # the longest window a trigger may ask
    worker_nice: int = 10
    worker_timeout_s: float = 600.0
    detector: DetectorSpec = DetectorSpec()
    gates: GatesSpec = GatesSpec()
    watch: WatchSpec = WatchSpec()  # [agent.watch]


@dataclass(frozen=True)
class ZenohSpec:
    """``[zenoh]``: the session the agent's API opens."""

    mode: str = "peer"
    listen: tuple[str, ...] = ("tcp/127.0.0.1:7447",)
    connect: tuple[str, ...] = ()
    config: Path | None = None  # a zenoh JSON5 file
    multicast_scouting: bool = False
