"""``[agent.watch]``: the drift watch's settings, defaults and bounds in this one place.

Each field's default is the setting's default; its ``metadata`` holds the checker's bounds
(``gt``, ``ge``, ``le``, ``choices``) so that ``check_watch`` (and any other checker) reads
them from here. ``[agent.watch.min_change]`` maps parameter names to the smallest change
that counts as a drift (SI; angles as ``name_deg`` in degrees or ``name`` in rad); a
parameter not named there gets ``default_min_change(name)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any

MODES = ("propose", "auto", "off")

# The smallest change that counts as a drift, by parameter (SI, rad). A knock of the laser
# by a degree must count, a healthy robot's window-to-window scatter (about 0.05 deg,
# 0.5 mm) must not.
MIN_CHANGE: dict[str, float] = {
    "laser_yaw": math.radians(0.3),
    "laser_x": 0.004,
    "laser_y": 0.004,
    "wheel_diameter": 0.0005,
    "wheel_radius": 0.00025,
    "wheel_radius_left": 0.00025,
    "wheel_radius_right": 0.00025,
    "wheelbase": 0.005,
    "wheel_separation": 0.005,
    "effective_track": 0.005,
    "half_length_plus_width": 0.005,
    "time_offset": 0.005,
}
MIN_CHANGE_ANGLE = math.radians(0.3)  # any other angle (steering offsets, ...)
MIN_CHANGE_OTHER = 0.005  # any other parameter (lengths in m, scales)


def default_min_change(name: str, is_angle: bool = False) -> float:
    """The built-in minimum change of parameter ``name`` (SI, rad)."""
    if name in MIN_CHANGE:
        return MIN_CHANGE[name]
    return MIN_CHANGE_ANGLE if is_angle else MIN_CHANGE_OTHER


@dataclass(frozen=True)
class WatchSpec:
    """``[agent.watch]``: calibrate windows of ordinary driving and judge each against the
    calibration in force; a drift confirmed by ``confirm`` agreeing windows is announced
    (``propose``), also applied when it passes the gates (``auto``), or nothing (``off``)."""

    mode: str = field(default="propose", metadata={"choices": MODES})
    window_s: float = field(default=60.0, metadata={"ge": 10.0, "le": 1800.0})  # s
    every_s: float = field(default=15.0, metadata={"ge": 1.0})  # s between window ends
    min_travel: float = field(default=8.0, metadata={"ge": 0.0})  # m in a window
    min_turn: float = field(default=math.pi, metadata={"ge": 0.0})  # rad of |turn| in it
    z_threshold: float = field(default=10.0, metadata={"gt": 0.0})  # combined sigma
    confirm: int = field(default=2, metadata={"ge": 1, "le": 100})  # agreeing windows
    keep: int = field(default=2000, metadata={"ge": 1})  # judged windows kept on disk
    min_change: dict[str, float] = field(default_factory=dict)  # parameter -> SI, rad

    def change_needed(self, name: str, is_angle: bool = False) -> float:
        """The smallest change of ``name`` that counts as a drift (SI, rad)."""
        return self.min_change.get(name, default_min_change(name, is_angle))


def watch_keys() -> dict[str, tuple[str, Any, dict[str, Any]]]:
    """Each scalar setting: (kind, default, bounds), read off ``WatchSpec``'s fields."""
    out = {}
    for f in fields(WatchSpec):
        if f.name == "min_change":
            continue
        kind = {"str": "string", "float": "number", "int": "integer"}[str(f.type)]
        out[f.name] = (kind, f.default, dict(f.metadata))
    return out


def check_watch(
    problems: Any, warnings: list[str], given: Any, model: Any, angles: Any
) -> WatchSpec:
    """``[agent.watch]`` checked into a WatchSpec (defaults where it has problems).

    ``angles(problems, warnings, path, table, model, positive_only=True)`` reads the
    ``[agent.watch.min_change]`` keys (``name`` / ``name_deg``) of ``model``'s parameters.
    """
    from contract.validate import Key, read, table

    path = ("agent", "watch")
    t = table(problems, path, given) or {}
    keys = {
        name: Key(kind, default, **bounds) for name, (kind, default, bounds) in watch_keys().items()
    }
    values = read(problems, path, t, keys, extra=("min_change",))
    change_t = table(problems, (*path, "min_change"), t.get("min_change")) or {}
    change = {}
    if model is not None:
        change = angles(problems, warnings, (*path, "min_change"), change_t, model,
                        positive_only=True)
    return WatchSpec(**values, min_change=change)
