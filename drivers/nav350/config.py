"""The ``[nav350]`` section of the robot file, validated into a Nav350Config.

Keys: ``host`` (required), ``port`` (2111 for cola-a, 2112 for cola-b), ``framing``
("cola-a" or "cola-b"), ``access_level`` (3) and ``password`` (8 hex digits, "F4724744"),
``layer``, ``frame_id`` ("laser"), ``pose_frame_id`` ("map"), ``connect_timeout``,
``reply_timeout``, ``startup_timeout``, ``backoff_max`` (s), ``scan_rate`` (Hz),
``range_min``/``range_max`` (m).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, fields
from typing import Any

from contract.robotfile import RobotFileError

DEFAULT_PORTS = {"cola-a": 2111, "cola-b": 2112}
DEFAULT_PASSWORD = 0xF4724744
_HEX8 = re.compile(r"[0-9A-Fa-f]{8}\Z")


class Nav350ConfigError(RobotFileError):
    """An invalid ``[nav350]`` section; the message names the key."""


@dataclass(frozen=True)
class Nav350Config:
    """How to reach and drive one NAV350 (times in s, lengths in m)."""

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


_FLOATS = {
    "connect_timeout": (0.01, 120.0),
    "reply_timeout": (0.01, 120.0),
    "startup_timeout": (0.01, 300.0),
    "backoff_initial": (0.001, 60.0),
    "backoff_max": (0.001, 60.0),
    "scan_rate": (0.1, 1000.0),
    "range_min": (0.0, 1000.0),
    "range_max": (0.0, 1000.0),
}
_INTS = {
    "port": (1, 65535),
    "access_level": (0, 255),
    "layer": (0, 65535),
    "max_frame_bytes": (64, 1 << 24),
}
_STRINGS = ("host", "framing", "frame_id", "pose_frame_id")
KNOWN_KEYS = tuple(f.name for f in fields(Nav350Config))


def _err(key: str, msg: str) -> Nav350ConfigError:
    return Nav350ConfigError(f"[nav350] {key}: {msg}")


def config_from_table(table: dict[str, Any]) -> Nav350Config:
    """Validate a raw ``[nav350]`` table (as parsed from TOML) into a Nav350Config."""
    if not isinstance(table, dict):
        raise Nav350ConfigError("[nav350] must be a table")
    values: dict[str, Any] = {}
    for key, raw in table.items():
        if key not in KNOWN_KEYS:
            raise Nav350ConfigError(f"[nav350] unknown key {key!r}; known: {sorted(KNOWN_KEYS)}")
        if key in _STRINGS:
            if not isinstance(raw, str) or not raw:
                raise _err(key, f"must be a non-empty string, got {raw!r}")
            values[key] = raw
        elif key in _INTS:
            lo, hi = _INTS[key]
            if isinstance(raw, bool) or not isinstance(raw, int):
                raise _err(key, f"must be an integer, got {raw!r}")
            if not lo <= raw <= hi:
                raise _err(key, f"{raw} is outside {lo}..{hi}")
            values[key] = raw
        elif key in _FLOATS:
            flo, fhi = _FLOATS[key]
            if isinstance(raw, bool) or not isinstance(raw, int | float):
                raise _err(key, f"must be a number, got {raw!r}")
            if not (math.isfinite(raw) and flo <= raw <= fhi):
                raise _err(key, f"{raw} is outside {flo}..{fhi}")
            values[key] = float(raw)
        elif key == "password":
            if not isinstance(raw, str) or not _HEX8.match(raw):
                raise _err(key, f"must be 8 hex digits in a string, e.g. 'F4724744', got {raw!r}")
            values[key] = int(raw, 16)
    if "host" not in values:
        raise Nav350ConfigError("[nav350] host is required (the sensor's IP address or name)")
    framing = values.get("framing", "cola-a")
    if framing not in DEFAULT_PORTS:
        raise _err("framing", f"{framing!r} is not one of {sorted(DEFAULT_PORTS)}")
    values.setdefault("port", DEFAULT_PORTS[framing])
    cfg = Nav350Config(**values)
    if cfg.range_max <= cfg.range_min:
        raise _err("range_max", f"{cfg.range_max} must exceed range_min {cfg.range_min}")
    if cfg.backoff_max < cfg.backoff_initial:
        raise _err("backoff_max", f"{cfg.backoff_max} is below backoff_initial")
    return cfg
