"""Parse and validate the robot file (TOML) into a RobotSpec, with errors naming the key.

Values are SI; a key ending in ``_deg`` is given in degrees and stored in radians under
the name without the suffix. Sections owned by other parts (``[nav350]``, ``[can]``,
``[calibration]``, ``[agent]``) are kept as raw tables for their owners to validate.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from contract.params import ModelParams, model_params

PASSTHROUGH_SECTIONS = ("nav350", "can", "calibration", "agent")
TOPIC_KEYS = ("scan", "joints", "laser_pose")


class RobotFileError(ValueError):
    """A robot file that is unreadable or invalid; the message names the key."""


@dataclass(frozen=True)
class Topics:
    joints: str = "/joint_states"
    scan: str | None = "/scan"
    laser_pose: str | None = None


@dataclass(frozen=True)
class RobotSpec:
    """A validated robot: model, joint names by role, initial guess and search box (SI)."""

    robot_id: str
    model: str
    joints: dict[str, str]
    initial: dict[str, float]
    bounds: dict[str, float]
    topics: Topics = Topics()
    sections: dict[str, dict[str, Any]] = field(default_factory=dict)

    @property
    def params(self) -> ModelParams:
        return model_params(self.model)

    @property
    def estimated(self) -> tuple[str, ...]:
        """Parameters with a non-zero bound, in the model's order."""
        return tuple(n for n in self.initial if self.bounds.get(n, 0.0) > 0.0)

    def with_initial(self, values: dict[str, float]) -> RobotSpec:
        """The same robot starting from ``values`` (the calibration in force); same box."""
        initial = {n: float(values.get(n, v)) for n, v in self.initial.items()}
        return replace(self, initial=initial)

    def joint_names(self) -> tuple[str, ...]:
        return tuple(self.joints[r] for r in self.params.joint_roles)


def _table(doc: dict, name: str, required: bool = True) -> dict:
    value = doc.get(name)
    if value is None:
        if required:
            raise RobotFileError(f"missing section [{name}]")
        return {}
    if not isinstance(value, dict):
        raise RobotFileError(f"[{name}] must be a table")
    return value


def _number(section: str, key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise RobotFileError(f"[{section}] {key} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise RobotFileError(f"[{section}] {key} must be finite, got {value!r}")
    return float(value)


def _values(section: str, table: dict, known: dict[str, bool]) -> dict[str, float]:
    """Read ``name`` or ``name_deg`` keys into radians/SI; ``known`` maps name -> is angle."""
    out: dict[str, float] = {}
    for key, raw in table.items():
        name = key.removesuffix("_deg")
        is_deg = key.endswith("_deg")
        if name not in known:
            raise RobotFileError(f"[{section}] unknown key {key!r}; known: {sorted(known)}")
        if is_deg and not known[name]:
            raise RobotFileError(f"[{section}] {key}: {name} is not an angle; drop '_deg'")
        if name in out:
            raise RobotFileError(f"[{section}] {name} is given twice (with and without _deg)")
        value = _number(section, key, raw)
        out[name] = math.radians(value) if is_deg else value
    return out


def parse_robot(doc: dict[str, Any]) -> RobotSpec:
    """Validate a parsed TOML document into a RobotSpec."""
    allowed = {"robot", "joints", "initial", "bounds", "topics", *PASSTHROUGH_SECTIONS}
    for key in doc:
        if key not in allowed:
            raise RobotFileError(f"unknown section [{key}]; known: {sorted(allowed)}")
    robot = _table(doc, "robot")
    for key in robot:
        if key not in ("id", "model"):
            raise RobotFileError(f"[robot] unknown key {key!r}; known: ['id', 'model']")
    robot_id = robot.get("id")
    if not isinstance(robot_id, str) or not robot_id:
        raise RobotFileError("[robot] id must be a non-empty string")
    try:
        model = model_params(str(robot.get("model", "")))
    except ValueError as exc:
        raise RobotFileError(f"[robot] model: {exc}") from None

    joints_table = _table(doc, "joints")
    for key, value in joints_table.items():
        if key not in model.joint_roles:
            raise RobotFileError(
                f"[joints] unknown key {key!r} for model {model.name}; "
                f"known: {list(model.joint_roles)}"
            )
        if not isinstance(value, str) or not value:
            raise RobotFileError(f"[joints] {key} must be a joint name (string)")
    for role in model.joint_roles:
        if role not in joints_table:
            raise RobotFileError(f"[joints] missing {role!r} for model {model.name}")

    infos = {p.name: p for p in model.all_parameters()}
    is_angle = {n: p.angle for n, p in infos.items()}
    given = _values("initial", _table(doc, "initial"), is_angle)
    bounds = _values("bounds", _table(doc, "bounds", required=False), is_angle)
    initial: dict[str, float] = {}
    for name, info in infos.items():
        if name in given:
            initial[name] = given[name]
        elif info.default is not None:
            initial[name] = info.default
        else:
            raise RobotFileError(f"[initial] missing {name!r} for model {model.name}")
        if info.positive and initial[name] <= 0.0:
            raise RobotFileError(f"[initial] {name} must be positive, got {initial[name]}")
    for name, half in bounds.items():
        if half < 0.0:
            raise RobotFileError(f"[bounds] {name} must be >= 0 (a half-width), got {half}")
        if name not in given and half > 0.0:
            raise RobotFileError(
                f"[bounds] {name} is bounded but has no value in [initial]; "
                f"give both to estimate it"
            )
        if infos[name].positive and initial[name] - half <= 0.0:
            raise RobotFileError(
                f"[bounds] {name}: the box {initial[name]} +- {half} reaches zero or below"
            )
        if infos[name].angle and half >= math.pi / 2:
            raise RobotFileError(f"[bounds] {name}: a half-width of 90 deg or more is no box")
    clean_bounds = {n: bounds.get(n, 0.0) for n in initial}

    topics_table = _table(doc, "topics", required=False)
    for key, value in topics_table.items():
        if key not in TOPIC_KEYS:
            raise RobotFileError(f"[topics] unknown key {key!r}; known: {list(TOPIC_KEYS)}")
        if not isinstance(value, str) or not value.startswith("/"):
            raise RobotFileError(f"[topics] {key} must be a topic name starting with '/'")
    pose_topic = topics_table.get("laser_pose")
    scan_topic = topics_table.get("scan", None if pose_topic else "/scan")
    topics = Topics(
        joints=topics_table.get("joints", "/joint_states"), scan=scan_topic, laser_pose=pose_topic
    )
    sections = {name: _table(doc, name, required=False) for name in PASSTHROUGH_SECTIONS}
    return RobotSpec(
        robot_id=robot_id,
        model=model.name,
        joints=dict(joints_table),
        initial=initial,
        bounds=clean_bounds,
        topics=topics,
        sections={k: v for k, v in sections.items() if v},
    )


def load_robot(path: str | Path) -> RobotSpec:
    """Read and validate a robot file; RobotFileError names the file and the key."""
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise RobotFileError(f"{path}: no such robot file") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise RobotFileError(f"{path}: not valid TOML: {exc}") from None
    try:
        return parse_robot(doc)
    except RobotFileError as exc:
        raise RobotFileError(f"{path}: {exc}") from None
