"""The robot file (TOML): RobotFile, its one error type, and loading.

Values are SI; a key ending in ``_deg`` is given in degrees and stored in radians under
the name without the suffix. Every section is validated when the file is loaded: the
contract checks its own sections (``contract.sections``, ``contract.parameters``); a
driver's section is checked by the reader the caller passes for it (the agent composes
the whole file: ``agent.robotfile``). Paths in the file resolve against the robot file's
folder. Warnings (suspicious but valid values) are in ``RobotFile.warnings``.
"""

from __future__ import annotations

import re
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from contract.jsonsafe import utf8_text
from contract.lasers import LaserSection, flatten, read_lasers
from contract.parameters import angles, initial_and_bounds
from contract.params import ModelParams, model_params
from contract.schema import Problems, Section, Text, check, table
from contract.sections import (
    AgentSection,
    CalibrationSection,
    GatesSection,
    TopicsSection,
    ZenohSection,
)
from contract.watch import WatchSection

# A driver section's reader: (raw table, model or None, base_dir) -> (value or None, problems)
SectionReader = Callable[[Any, ModelParams | None, Path], tuple[Any, Problems]]
CONTRACT_SECTIONS = ("robot", "joints", "initial", "bounds", "topics", "calibration", "lasers")
RAW_SECTIONS = ("nav350", "can", "calibration", "agent", "zenoh")  # kept as given, too
ENDPOINT = re.compile(r"[a-z][a-z0-9+-]*/(\[[0-9A-Fa-f:.]+\]|[^/\s:\[\]]+):(\d{1,5})([?#].*)?\Z")


class RobotFileError(ValueError):
    """A robot file that is unreadable or invalid; each line names one key.

    ``errors`` holds the lines (``[section.sub] key must ...``) without the file name.
    """

    def __init__(self, message: str, errors: list[str] | None = None) -> None:
        super().__init__(message)
        self.errors = list(errors) if errors is not None else [message]


@dataclass(frozen=True)
class RobotFile:
    """A validated robot file: model, joints by role, initial guess and box (SI), and the
    typed ``[calibration]`` overrides, ``[agent]``, ``[zenoh]`` and the drivers' sections
    (``can``, ``nav350``: the models their drivers own)."""

    robot_id: str
    model: str
    joints: dict[str, str]
    initial: dict[str, float]
    bounds: dict[str, float]
    topics: TopicsSection = TopicsSection()
    sections: dict[str, dict[str, Any]] = field(default_factory=dict)  # raw tables, as given
    calibration: dict[str, Any] = field(default_factory=dict)  # engine settings overridden
    can: Any = None  # drivers.can.section.CanConfig
    nav350: Any = None  # drivers.nav350.config.Nav350Config
    agent: AgentSection = AgentSection()
    zenoh: ZenohSection = ZenohSection()
    warnings: list[str] = field(default_factory=list)
    path: Path | None = None  # the robot file, when loaded from one
    base_dir: Path = field(default_factory=Path.cwd)  # where relative paths resolved
    lasers: dict[str, LaserSection] = field(default_factory=dict)  # [lasers]; empty: one

    @property
    def model_params(self) -> ModelParams:
        return model_params(self.model).with_lasers(tuple(self.lasers))

    @property
    def kinematic_names(self) -> tuple[str, ...]:
        """The model's own parameters (no laser's), in the model's order."""
        return tuple(p.name for p in model_params(self.model).parameters)

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Every parameter of the model, in the model's order (the owner of that order)."""
        return tuple(p.name for p in self.model_params.all_parameters())

    @property
    def estimated(self) -> tuple[str, ...]:
        """Parameters with a non-zero bound, in the model's order."""
        return tuple(n for n in self.parameter_names if self.bounds.get(n, 0.0) > 0.0)

    def with_initial(self, values: dict[str, float]) -> RobotFile:
        """The same robot starting from ``values`` (the calibration in force); same box."""
        initial = {n: float(values.get(n, v)) for n, v in self.initial.items()}
        return replace(self, initial=initial)

    def joint_names(self) -> tuple[str, ...]:
        """Joint names in the model's role order (the JointState order)."""
        return tuple(self.joints[r] for r in self.model_params.joint_roles)

    def ordered(
        self, values: dict[str, float], names: tuple[str, ...] | None = None
    ) -> list[float]:
        """``values`` as a list in ``names``' order (default: ``estimated``)."""
        return [values[n] for n in (self.estimated if names is None else names)]


class RobotSection(Section):
    """``[robot]``: the robot's id and its steering geometry."""

    id: Text
    model: Text


def calibration_overrides(given: object) -> dict[str, Any]:
    """The engine settings a ``[calibration]`` table (or the command line) overrides;
    ``given`` is the raw value (absent: None; not a table: RobotFileError)."""
    problems = Problems()
    options = _calibration(problems, given)
    if problems:
        raise RobotFileError("\n".join(problems), list(problems))
    return options


def _calibration(problems: Problems, given: object) -> dict[str, Any]:
    t = table(problems, ("calibration",), given) or {}
    options = check(CalibrationSection, problems, ("calibration",), t)
    return {} if options is None else options.model_dump(include=set(t))


def _topics(problems: Problems, given: object) -> TopicsSection:
    t = table(problems, ("topics",), given) or {}
    values = check(_TopicNames, problems, ("topics",), t)
    named = {} if values is None else values.model_dump(include=set(t))
    for key, value in list(named.items()):
        if not value.startswith("/"):
            problems.add(
                ("topics",), f"{key} must be a topic name starting with '/', got {value!r}"
            )
            del named[key]
    pose = named.get("laser_pose")
    return TopicsSection(
        joints=named.get("joints", TopicsSection().joints),
        scan=named.get("scan", None if pose else TopicsSection().scan),
        laser_pose=pose,
    )


class _TopicNames(Section):
    scan: Text = "/scan"
    joints: Text = "/joint_states"
    laser_pose: Text = "/laser_pose"


def _agent(
    problems: Problems, given: object, model: ModelParams | None, base_dir: Path,
    warnings: list[str], lasers: dict[str, LaserSection] | None = None,
) -> AgentSection:
    """``[agent]`` with its sub-tables, paths resolved (defaults where it has problems)."""
    agent = dict(table(problems, ("agent",), given) or {})
    gates = agent.get("gates")
    sigma_given: Any = None
    if isinstance(gates, dict):
        sigma_given = gates.get("max_sigma")
        agent["gates"] = {k: v for k, v in gates.items() if k != "max_sigma"}
    watch = agent.get("watch")
    change_given: Any = None
    if isinstance(watch, dict):  # its keys are the model's parameters: checked below
        change_given = watch.get("min_change")
        agent["watch"] = {k: v for k, v in watch.items() if k != "min_change"}
    section = check(AgentSection, problems, ("agent",), agent, context={"base_dir": base_dir})
    path = ("agent", "gates", "max_sigma")
    sigma_t = flatten(problems, path, table(problems, path, sigma_given) or {}, lasers or {}) or {}
    sigma = angles(problems, warnings, path, sigma_t, model, positive_only=True) if model else {}
    section = section or AgentSection()
    gates_section: GatesSection = section.gates.model_copy(update={"max_sigma": sigma})
    path = ("agent", "watch", "min_change")
    change_t = flatten(problems, path, table(problems, path, change_given) or {}, lasers or {})
    change_t = change_t or {}
    change = angles(problems, warnings, path, change_t, model, positive_only=True) if model else {}
    watch_section: WatchSection = section.watch.model_copy(update={"min_change": change})
    return section.model_copy(update={"gates": gates_section, "watch": watch_section})


def _zenoh(problems: Problems, given: object, base_dir: Path) -> ZenohSection:
    """``[zenoh]``: mode, endpoints ``proto/host:port``, a JSON5 config file that exists."""
    z = table(problems, ("zenoh",), given) or {}
    section = check(ZenohSection, problems, ("zenoh",), z, context={"base_dir": base_dir})
    if section is None:
        return ZenohSection()
    for key in ("listen", "connect"):
        for i, endpoint in enumerate(getattr(section, key)):
            m = ENDPOINT.match(endpoint)
            if m is None or int(m.group(2)) > 65535:
                problems.add(
                    ("zenoh",),
                    f"{key}[{i}] must look like proto/host:port "
                    f"(e.g. tcp/127.0.0.1:7447), got {endpoint!r}",
                )
    return section


def check_robot(
    doc: dict[str, Any],
    base_dir: Path,
    path: Path | None = None,
    readers: Mapping[str, SectionReader] | None = None,
) -> RobotFile:
    """Validate a parsed robot file; RobotFileError lists every problem, one per line.
    ``readers`` check the drivers' sections (``can``, ``nav350``) by name."""
    readers = dict(readers or {})
    known = (*CONTRACT_SECTIONS, *readers, "agent", "zenoh")
    problems = Problems()
    warnings: list[str] = []
    if not isinstance(doc, dict):
        raise RobotFileError(f"a robot file is a TOML document, got {type(doc).__name__}")
    for key in doc:
        if key not in known:
            problems.append(f"unknown section [{key}]; known: {sorted(known)}")
    if "robot" not in doc:
        problems.add(("robot",), "section is required")
    robot_t = table(problems, ("robot",), doc.get("robot")) if "robot" in doc else None
    robot = check(RobotSection, problems, ("robot",), robot_t) if robot_t is not None else None
    model = None
    lasers = read_lasers(problems, doc.get("lasers"))
    if robot is not None:
        try:
            model = model_params(robot.model).with_lasers(tuple(lasers))
        except ValueError as exc:
            problems.add(("robot",), f"model: {exc}")
    joints: dict[str, str] = {}
    initial: dict[str, float] = {}
    bounds: dict[str, float] = {}
    if model is not None:
        joints = _joints(problems, doc, model)
        initial_t = flatten(
            problems, ("initial",), table(problems, ("initial",), doc.get("initial")), lasers
        )
        bounds_t = flatten(
            problems, ("bounds",), table(problems, ("bounds",), doc.get("bounds")), lasers
        )
        if "initial" not in doc:
            problems.add(("initial",), "section is required")
        initial, bounds = initial_and_bounds(
            problems, warnings, initial_t, bounds_t, model, has_initial="initial" in doc
        )
    topics = _topics(problems, doc.get("topics"))
    if lasers:
        given_topics = doc.get("topics")
        topics_t: dict[str, Any] = given_topics if isinstance(given_topics, dict) else {}
        for key in ("scan", "laser_pose"):
            if key in topics_t:
                problems.add(("topics",), f"{key}: with [lasers], each laser names its topic "
                             "in [lasers.<name>] topic")
        topics = TopicsSection(joints=topics.joints, scan=None, laser_pose=None)
    calibration = _calibration(problems, doc.get("calibration"))
    drivers: dict[str, Any] = {}
    for name, reader in readers.items():
        if name in doc:
            drivers[name], more = reader(doc[name], model, base_dir)
            problems.extend(more)
    agent = _agent(problems, doc.get("agent"), model, base_dir, warnings, lasers)
    zenoh = _zenoh(problems, doc.get("zenoh"), base_dir)
    if problems:
        raise RobotFileError("\n".join(problems), list(problems))
    assert robot is not None and model is not None
    return RobotFile(
        robot_id=robot.id,
        model=model.name,
        joints=joints,
        initial=initial,
        bounds=bounds,
        topics=topics,
        sections={k: doc[k] for k in RAW_SECTIONS if k in doc},
        calibration=calibration,
        can=drivers.get("can"),
        nav350=drivers.get("nav350"),
        agent=agent,
        zenoh=zenoh,
        warnings=warnings,
        path=path,
        base_dir=base_dir,
        lasers=lasers,
    )


def _joints(problems: Problems, doc: dict[str, Any], model: ModelParams) -> dict[str, str]:
    """``[joints]``: the JointState name of each of the model's joint roles."""
    if "joints" not in doc:
        problems.add(("joints",), "section is required")
        return {}
    given = table(problems, ("joints",), doc.get("joints")) or {}
    out: dict[str, str] = {}
    for role, name in given.items():
        if role not in model.joint_roles:
            problems.add(("joints",), f"unknown key {role!r}; known: {sorted(model.joint_roles)}")
        elif not isinstance(name, str) or not name:
            problems.add(("joints",), f"{role} must be a non-empty string, got {name!r}")
        else:
            out[role] = name
    for role in model.joint_roles:
        if role not in given:
            problems.add(("joints",), f"{role} is required for model {model.name}")
    return out


def parse_robot(
    doc: dict[str, Any],
    base_dir: str | Path | None = None,
    readers: Mapping[str, SectionReader] | None = None,
) -> RobotFile:
    """Validate a parsed TOML document; relative paths resolve against ``base_dir``
    (default: the current directory). A document TOML cannot give (a key that is not a
    string, a string that is not text) is a RobotFileError naming where."""
    problems = list(_not_toml(doc, ()))
    if problems:
        raise RobotFileError("; ".join(problems), problems)
    base = Path.cwd() if base_dir is None else Path(base_dir).resolve()
    return check_robot(doc, base, readers=readers)


def _not_toml(value: Any, path: tuple[str, ...]) -> list[str]:
    """Where ``value`` holds what no TOML document does: a key that is not a string, a
    string with a lone surrogate (an API caller's dict, not a parsed file)."""
    where = f"[{'.'.join(path)}]" if path else "the document"
    if isinstance(value, dict):
        out = []
        for key, item in value.items():
            if not isinstance(key, str) or not utf8_text(key):
                out.append(f"{where} key {key!r} is not a string TOML can hold")
            else:
                out += _not_toml(item, (*path, key))
        return out
    if isinstance(value, list):
        return [p for item in value for p in _not_toml(item, path)]
    if isinstance(value, str) and not utf8_text(value):
        return [f"{where} holds {value!r}, not text (a lone surrogate)"]
    return []



def load_robot(path: str | Path, readers: Mapping[str, SectionReader] | None = None) -> RobotFile:
    """Read and validate a robot file; RobotFileError names the file and each bad key."""
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise RobotFileError(f"{path}: no such robot file") from None
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise RobotFileError(f"{path}: not valid TOML: {exc}") from None
    try:
        return check_robot(doc, path.resolve().parent, path, readers)
    except RobotFileError as exc:
        lines = exc.errors
        text = lines[0] if len(lines) == 1 else f"{len(lines)} problems:\n  " + "\n  ".join(lines)
        raise RobotFileError(f"{path}: {text}", lines) from None
