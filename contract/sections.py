"""The robot file's sections the contract owns, as typed models (SI units, radians, Paths).

``[topics]``, ``[calibration]``, ``[agent]`` (with ``[agent.detector]``, ``[agent.gates]``)
and ``[zenoh]``: each key's type, default and bound written once, as a field (see
``contract.schema``). The drivers own ``[can]`` and ``[nav350]``; the agent composes the
whole file (``agent.robotfile``).
"""

from __future__ import annotations

from contextlib import suppress
from pathlib import Path
from typing import Any, Literal

from pydantic import Field, ValidationInfo, field_validator, model_validator

from contract.choices import PAIRINGS, PairingName
from contract.schema import Number, Section, Texts, resolve
from contract.watch import WatchSection


def _base_dir(info: ValidationInfo) -> Path:
    context = info.context or {}
    return Path(context.get("base_dir") or Path.cwd())


def as_path(value: object, info: ValidationInfo, *, must_exist: bool = False) -> object:
    """A path key: a non-empty string resolved against the robot file's folder."""
    if isinstance(value, Path) or value is None:
        return value
    if not isinstance(value, str) or not value:
        raise ValueError(f"must be a non-empty string, got {value!r}")
    path = resolve(_base_dir(info), value)
    if must_exist and not path.is_file():
        raise ValueError(f"{value!r}: no such file {path}")
    return path


class TopicsSection(Section):
    """``[topics]``: where the log's streams are (no laser_pose: scans on ``scan``)."""

    joints: str = "/joint_states"
    scan: str | None = "/scan"
    laser_pose: str | None = None


class CalibrationSection(Section):
    """``[calibration]``: the engine settings a robot file (or the command line) may set;
    the defaults are the ones measured best (see bench/)."""

    segment_length: Number = Field(0.5, gt=0.0)  # m of travel between key instants
    segment_angle: Number = Field(0.5, gt=0.0)  # rad of rotation between key instants
    pairing: PairingName = "consecutive"
    use_heading: bool = True
    deskew: bool = True
    refine_matches: bool = True  # deskew + match again with the first solution
    cross_laser_matching: bool = True  # several lasers: match their scans against each other


class DetectorSection(Section):
    """``[agent.detector]``: when a drive counts as the calibration manoeuvre."""

    max_speed: Number = Field(0.4, gt=0.0)  # m/s, mean speed of any chunk
    min_turns: Number = Field(1.0, gt=0.0)  # turns (of 2 pi) per half, on average
    min_travel: Number = Field(10.0, gt=0.0)  # m over the whole manoeuvre
    min_radius_ratio: Number = Field(2.0, gt=1.0)  # radius of a half's first / last eighth
    min_steady_change: Number = Field(0.03, ge=0.0)  # the radius changes this much an eighth
    radius_tolerance: Number = Field(0.2, ge=0.0)  # a chunk may go against the trend this much
    max_radius: Number = Field(8.0, gt=0.0)  # m; straighter than this is not turning
    min_radius: Number = Field(0.2, gt=0.0)  # m; tighter than this is turning on the spot
    max_pause: Number = Field(2.0, gt=0.0)  # s standing still inside the manoeuvre
    max_reversal_travel: Number = Field(2.0, gt=0.0)  # m between the halves
    chunk_length: Number = Field(0.2, gt=0.0)  # m of travel per radius estimate
    chunk_angle: Number = Field(0.5, gt=0.0)  # rad of turn per radius estimate at most

    @model_validator(mode="after")
    def _radii(self) -> DetectorSection:
        if self.min_radius >= self.max_radius:
            raise ValueError("min_radius must be < max_radius")
        return self


class GatesSection(Section):
    """``[agent.gates]``: when a calibration result is accepted."""

    max_rejected_fraction: Number = Field(0.3, ge=0.0, le=1.0)
    max_sigma: dict[str, float] = Field(default_factory=dict)  # parameter -> SI (rad)
    min_cost_reduction: Number = Field(0.0, ge=0.0, le=1.0)  # final <= initial minus this
    max_jump_sigma: Number = Field(6.0, gt=0.0)
    min_cost_gain_for_jump: Number = Field(0.5, ge=0.0)


class AgentSection(Section):
    """``[agent]``: the daemon's directories, recording, triggers, worker and gates."""

    state_dir: Path = Path("/var/lib/selfcal")
    log_dir: Path = Path("/var/lib/selfcal/logs")  # default: state_dir / "logs"
    disk_budget_mb: Number = Field(2000.0, gt=0.0)
    segment_s: Number = Field(60.0, gt=0.0)
    flush_s: Number = Field(1.0, gt=0.0)
    calibrate_on_startup: bool = False
    window_margin_s: Number = Field(5.0, ge=0.0)
    max_request_s: Number = Field(1800.0, gt=0.0)  # the longest window a trigger may ask
    worker_nice: int = Field(10, ge=0, le=19)
    worker_timeout_s: Number = Field(600.0, gt=0.0)
    detector: DetectorSection = DetectorSection()
    gates: GatesSection = GatesSection()
    watch: WatchSection = WatchSection()  # [agent.watch]

    @model_validator(mode="before")
    @classmethod
    def _logs_beside_the_state(cls, data: Any, info: ValidationInfo) -> Any:
        if isinstance(data, dict) and "log_dir" not in data:
            state = data.get("state_dir", cls.model_fields["state_dir"].default)
            if isinstance(state, str | Path) and str(state):
                with suppress(ValueError):  # state_dir's own check names what is wrong
                    data = {**data, "log_dir": Path(str(as_path(state, info))) / "logs"}
        return data

    @field_validator("state_dir", "log_dir", mode="before")
    @classmethod
    def _path(cls, value: object, info: ValidationInfo) -> object:
        return as_path(value, info)


class ZenohSection(Section):
    """``[zenoh]``: the session the agent's API opens."""

    mode: Literal["peer", "client", "router"] = "peer"
    listen: Texts = ("tcp/127.0.0.1:7447",)
    connect: Texts = ()
    config: Path | None = None  # a zenoh JSON5 file
    multicast_scouting: bool = False

    @field_validator("config", mode="before")
    @classmethod
    def _config_file(cls, value: object, info: ValidationInfo) -> object:
        return as_path(value, info, must_exist=True)


__all__ = [
    "PAIRINGS",
    "AgentSection",
    "CalibrationSection",
    "DetectorSection",
    "GatesSection",
    "TopicsSection",
    "ZenohSection",
]
