"""The NAV350 driver's ``[nav350]`` section as a typed model (validated at load time).

Keys: ``host`` (required), ``port`` (2111 for cola-a, 2112 for cola-b), ``framing``,
``access_level`` and ``password`` (8 hex digits in a string), ``layer``, ``frame_id``,
``pose_frame_id``, the timeouts and back-off (s), ``scan_rate`` (Hz), ``range_min`` /
``range_max`` (m), ``max_frame_bytes``; each default and bound is its field below.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any, Literal

from pydantic import Field, model_validator

from contract.params import ModelParams
from contract.robotfile import RobotFileError
from contract.schema import Number, Problems, Section, Text, check, hint, table
from drivers.nav350.defaults import DEFAULT_PASSWORD, DEFAULT_PORTS

_HEX8 = re.compile(r"[0-9A-Fa-f]{8}\Z")

__all__ = ["DEFAULT_PASSWORD", "DEFAULT_PORTS", "Nav350Config", "check_nav350", "config_from_table"]


class Nav350Config(Section):
    """``[nav350]``: how to reach and drive one NAV350 (times in s, lengths in m)."""

    host: Text = Field(json_schema_extra=hint(" (the sensor's IP address or name)"))
    port: int = Field(0, ge=1, le=65535)  # absent: the framing's port
    framing: Literal["cola-a", "cola-b"] = "cola-a"
    access_level: int = Field(3, ge=0, le=255)
    password: int = DEFAULT_PASSWORD
    layer: int = Field(0, ge=0, le=65535)
    frame_id: Text = "laser"
    pose_frame_id: Text = "map"
    connect_timeout: Number = Field(3.0, ge=0.01, le=120.0)
    reply_timeout: Number = Field(5.0, ge=0.01, le=120.0)
    startup_timeout: Number = Field(10.0, ge=0.01, le=300.0)
    backoff_initial: Number = Field(0.1, ge=0.001, le=60.0)
    backoff_max: Number = Field(1.0, ge=0.001, le=60.0)
    scan_rate: Number = Field(8.0, ge=0.1, le=1000.0)
    range_min: Number = Field(0.05, ge=0.0, le=1000.0)
    range_max: Number = Field(250.0, ge=0.0, le=1000.0)
    max_frame_bytes: int = Field(1 << 16, ge=64, le=1 << 24)

    @model_validator(mode="before")
    @classmethod
    def _port_of_the_framing(cls, data: Any) -> Any:
        if isinstance(data, dict) and data.get("port") is None:
            framing = data.get("framing", "cola-a")  # not a framing: its own check says so
            port = DEFAULT_PORTS.get(framing) if isinstance(framing, str) else None
            data = {**data, "port": port or DEFAULT_PORTS["cola-a"]}
        return data

    @model_validator(mode="after")
    def _ranges(self) -> Nav350Config:
        if self.range_max <= self.range_min:
            raise ValueError(f"range_max {self.range_max} must exceed range_min {self.range_min}")
        if self.backoff_max < self.backoff_initial:
            raise ValueError(
                f"backoff_max {self.backoff_max} must not be below backoff_initial "
                f"{self.backoff_initial}"
            )
        return self

    @property
    def scan_period(self) -> float:
        return 1.0 / self.scan_rate


def check_nav350(
    given: Any, model: ModelParams | None = None, base_dir: Path | None = None
) -> tuple[Nav350Config | dict[str, Nav350Config] | None, Problems]:
    """``[nav350]`` into a Nav350Config (None when it has problems, which are returned); a
    robot with [lasers] may give one ``[nav350.<laser>]`` table per laser instead (a dict
    of them by laser name)."""
    problems = Problems()
    nav = table(problems, ("nav350",), given)
    if nav is None:
        return None, problems
    if model is not None and model.lasers and any(isinstance(v, dict) for v in nav.values()):
        configs: dict[str, Nav350Config] = {}
        for name, sub in nav.items():
            if name not in model.lasers:
                problems.add(("nav350",), f"unknown laser {name!r} (in [nav350.{name}]); "
                             f"known lasers: {list(model.lasers)}")
            elif not isinstance(sub, dict):
                problems.add(("nav350",), f"{name}: with [nav350.<laser>] tables every key "
                             f"is a laser's table, got {sub!r}")
            else:
                config = _one(problems, ("nav350", name), sub)
                if config is not None:
                    configs[name] = config
        return (None if problems else configs), problems
    config = _one(problems, ("nav350",), nav)
    return (None if problems else config), problems


def _one(problems: Problems, path: tuple[str, ...], nav: dict[str, Any]) -> Nav350Config | None:
    """One NAV350's table (its password as 8 hex digits)."""
    password = nav.get("password", f"{DEFAULT_PASSWORD:08X}")
    if not (isinstance(password, str) and _HEX8.match(password)):
        problems.add(
            path,
            f"password must be 8 hex digits in a string, e.g. '{DEFAULT_PASSWORD:08X}', "
            f"got {password!r}",
        )
        password = f"{DEFAULT_PASSWORD:08X}"
    values = {**nav, "password": int(password, 16)}
    return check(Nav350Config, problems, path, values)


def config_from_table(table: dict[str, Any]) -> Nav350Config:
    """Validate a raw ``[nav350]`` table (as parsed from TOML) into a Nav350Config."""
    config, problems = check_nav350(table)
    if not isinstance(config, Nav350Config):
        raise RobotFileError("\n".join(problems), list(problems))
    return config
