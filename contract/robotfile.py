"""The robot file (TOML): RobotSpec, its one error type, and loading.

Values are SI; a key ending in ``_deg`` is given in degrees and stored in radians under
the name without the suffix. Every section is validated when the file is loaded
(``contract.robotcheck``, imported only then); paths in the file resolve against the
robot file's folder. Warnings (suspicious but valid values) are in ``RobotSpec.warnings``.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from contract.params import ModelParams, model_params

if TYPE_CHECKING:
    from contract.sections import AgentSpec, CanSpec, Nav350Config, ZenohSpec


class RobotFileError(ValueError):
    """A robot file that is unreadable or invalid; each line names one key.

    ``errors`` holds the lines (``[section.sub] key must ...``) without the file name.
    """

    def __init__(self, message: str, errors: list[str] | None = None) -> None:
        super().__init__(message)
        self.errors = list(errors) if errors is not None else [message]


@dataclass(frozen=True)
class Topics:
    joints: str = "/joint_states"
    scan: str | None = "/scan"
    laser_pose: str | None = None


def _default_agent() -> AgentSpec:
    from contract.sections import AgentSpec

    return AgentSpec()


def _default_zenoh() -> ZenohSpec:
    from contract.sections import ZenohSpec

    return ZenohSpec()


@dataclass(frozen=True)
class RobotSpec:
    """A validated robot file: model, joints by role, initial guess and box (SI), and the
    typed ``[calibration]`` overrides, ``[can]``, ``[nav350]``, ``[agent]``, ``[zenoh]``."""

    robot_id: str
    model: str
    joints: dict[str, str]
    initial: dict[str, float]
    bounds: dict[str, float]
    topics: Topics = Topics()
    sections: dict[str, dict[str, Any]] = field(default_factory=dict)  # raw tables, as given
    calibration: dict[str, Any] = field(default_factory=dict)  # engine settings overridden
    can: CanSpec | None = None
    nav350: Nav350Config | None = None
    agent: AgentSpec = field(default_factory=_default_agent)
    zenoh: ZenohSpec = field(default_factory=_default_zenoh)
    warnings: list[str] = field(default_factory=list)
    path: Path | None = None  # the robot file, when loaded from one
    base_dir: Path = field(default_factory=Path.cwd)  # where relative paths resolved

    @property
    def params(self) -> ModelParams:
        return model_params(self.model)

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Every parameter of the model, in the model's order (the owner of that order)."""
        return tuple(p.name for p in self.params.all_parameters())

    @property
    def estimated(self) -> tuple[str, ...]:
        """Parameters with a non-zero bound, in the model's order."""
        return tuple(n for n in self.parameter_names if self.bounds.get(n, 0.0) > 0.0)

    def with_initial(self, values: dict[str, float]) -> RobotSpec:
        """The same robot starting from ``values`` (the calibration in force); same box."""
        initial = {n: float(values.get(n, v)) for n, v in self.initial.items()}
        return replace(self, initial=initial)

    def joint_names(self) -> tuple[str, ...]:
        """Joint names in the model's role order (the JointState order)."""
        return tuple(self.joints[r] for r in self.params.joint_roles)

    def ordered(
        self, values: dict[str, float], names: tuple[str, ...] | None = None
    ) -> list[float]:
        """``values`` as a list in ``names``' order (default: ``estimated``)."""
        return [values[n] for n in (self.estimated if names is None else names)]


def parse_robot(doc: dict[str, Any], base_dir: str | Path | None = None) -> RobotSpec:
    """Validate a parsed TOML document; relative paths resolve against ``base_dir``
    (default: the current directory)."""
    from contract.robotcheck import check_robot

    base = Path.cwd() if base_dir is None else Path(base_dir).resolve()
    return check_robot(doc, base)


def load_robot(path: str | Path) -> RobotSpec:
    """Read and validate a robot file; RobotFileError names the file and each bad key."""
    from contract.robotcheck import check_robot

    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise RobotFileError(f"{path}: no such robot file") from None
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise RobotFileError(f"{path}: not valid TOML: {exc}") from None
    try:
        return check_robot(doc, path.resolve().parent, path)
    except RobotFileError as exc:
        lines = exc.errors
        text = lines[0] if len(lines) == 1 else f"{len(lines)} problems:\n  " + "\n  ".join(lines)
        raise RobotFileError(f"{path}: {text}", lines) from None
