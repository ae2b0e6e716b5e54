"""Validate a whole robot file (parsed TOML) into a RobotSpec: every section, every key.

Called by ``contract.robotfile.parse_robot`` (imported only when a file is loaded, so
``selfcal --help`` does not pay for it). Every problem is collected as one line
``[section.sub] key must ...`` and all of them are raised together as a RobotFileError.
Values become SI and radians (``_deg`` keys are converted); paths are resolved against
the robot file's folder.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

from contract.params import ModelParams, model_params
from contract.robotfile import RobotFileError, RobotSpec, Topics
from contract.sections import (
    ANGLE_UNITS,
    DEFAULT_BUS,
    DEFAULT_PORTS,
    PAIRINGS,
    AgentSpec,
    AngleSignal,
    CanSpec,
    CounterSignal,
    DetectorSpec,
    GatesSpec,
    JointSignal,
    Nav350Config,
    ZenohSpec,
)
from contract.validate import REQUIRED, Key, Problems, read, table
from contract.watchspec import check_watch

SECTIONS = (
    "robot",
    "joints",
    "initial",
    "bounds",
    "topics",
    "calibration",
    "can",
    "nav350",
    "agent",
    "zenoh",
)
TOPIC_KEYS = ("scan", "joints", "laser_pose")
FULL_TURN = 2.0 * math.pi
KeyPath = tuple[str, ...]

# ------------------------------------------------------------------ [robot] .. [topics]


def _angles(
    problems: Problems,
    warnings: list[str],
    path: KeyPath,
    given: dict,
    model: ModelParams,
    *,
    positive_only: bool = False,
) -> dict[str, float]:
    """``name`` / ``name_deg`` keys of ``model``'s parameters, in SI and radians."""
    infos = {p.name: p for p in model.all_parameters()}
    out: dict[str, float] = {}
    for key, raw in given.items():
        name = key.removesuffix("_deg")
        is_deg = key.endswith("_deg")
        info = infos.get(name)
        if info is None:
            problems.add(
                path,
                f"unknown key {key!r} for model {model.name}; known: "
                f"{[p.name + ('_deg' if p.angle else '') for p in infos.values()]}",
            )
            continue
        if is_deg and not info.angle:
            problems.add(path, f"{key}: {name} is not an angle; drop '_deg'")
            continue
        if name in out:
            problems.add(path, f"{name} is given twice (with and without _deg)")
            continue
        value, error = Key("number", gt=0.0 if positive_only else None).check(raw)
        if error is not None:
            problems.add(path, f"{key} {error}")
            continue
        value = math.radians(value) if is_deg else value
        if info.angle and abs(value) > FULL_TURN:
            if is_deg:
                warnings.append(f"[{'.'.join(path)}] {key} = {raw!r} is more than a full turn")
            else:
                warnings.append(
                    f"[{'.'.join(path)}] {key} = {raw!r} rad is more than a full turn: "
                    f"degrees? write {name}_deg = {raw!r}"
                )
        out[name] = value
    return out


def _initial_and_bounds(
    problems: Problems, warnings: list[str], doc: dict, model: ModelParams
) -> tuple[dict[str, float], dict[str, float]]:
    infos = {p.name: p for p in model.all_parameters()}
    given_t = table(problems, ("initial",), doc.get("initial"))
    bounds_t = table(problems, ("bounds",), doc.get("bounds"))
    if "initial" not in doc:
        problems.add(("initial",), "section is required")
    given = _angles(problems, warnings, ("initial",), given_t or {}, model)
    bounds = _angles(problems, warnings, ("bounds",), bounds_t or {}, model)
    named = {k.removesuffix("_deg") for k in given_t or {}}
    initial: dict[str, float] = {}
    for name, info in infos.items():
        if name in given:
            initial[name] = given[name]
        elif info.default is not None:
            initial[name] = info.default
        elif name not in named and given_t is not None and "initial" in doc:
            problems.add(
                ("initial",),
                f"{name}{'_deg' if info.angle else ''} is required for model {model.name}",
            )
            continue
        else:
            continue  # given but bad: already a problem
        if info.positive and initial[name] <= 0.0:
            problems.add(("initial",), f"{name} must be > 0, got {initial[name]!r}")
    for name, half in bounds.items():
        if half < 0.0:
            problems.add(("bounds",), f"{name} must be >= 0 (a half-width), got {half!r}")
            continue
        if name not in given and half > 0.0:
            if name in initial:  # has a default
                problems.add(
                    ("bounds",),
                    f"{name} is bounded but has no value in [initial]; give both to estimate it",
                )
            continue
        if name not in initial:
            continue
        if infos[name].positive and initial[name] > 0.0 and initial[name] - half <= 0.0:
            problems.add(
                ("bounds",), f"{name}: the box {initial[name]} +- {half} reaches zero or below"
            )
        if infos[name].angle and half >= math.pi / 2:
            problems.add(("bounds",), f"{name}: a half-width of 90 deg or more is no box")
    return initial, {n: bounds.get(n, 0.0) for n in initial}


def _topics(problems: Problems, doc: dict) -> Topics:
    t = table(problems, ("topics",), doc.get("topics")) or {}
    keys = {k: Key("string") for k in TOPIC_KEYS}
    values = read(problems, ("topics",), t, keys, defaults=False)
    for key, value in list(values.items()):
        if not value.startswith("/"):
            problems.add(
                ("topics",), f"{key} must be a topic name starting with '/', got {value!r}"
            )
            del values[key]
    pose = values.get("laser_pose")
    return Topics(
        joints=values.get("joints", "/joint_states"),
        scan=values.get("scan", None if pose else "/scan"),
        laser_pose=pose,
    )


# ------------------------------------------------------------------ [calibration]

CALIBRATION_KEYS = {
    "segment_length": Key("number", gt=0.0),
    "segment_angle": Key("number", gt=0.0),
    "pairing": Key("string", choices=PAIRINGS),
    "use_heading": Key("bool"),
    "deskew": Key("bool"),
    "refine_matches": Key("bool"),
}


def calibration_overrides(given: object) -> dict[str, Any]:
    """The engine settings a ``[calibration]`` table (or the command line) overrides;
    ``given`` is the raw value (absent: None; not a table: RobotFileError)."""
    problems = Problems()
    t = table(problems, ("calibration",), given) or {}
    keys = {k: Key(v.kind, None, v.gt, choices=v.choices) for k, v in CALIBRATION_KEYS.items()}
    values = read(problems, ("calibration",), t, keys, defaults=False)
    if problems:
        raise RobotFileError("\n".join(problems))
    return values


# ------------------------------------------------------------------ [can]

CAN_KEYS = {
    "dbc": Key("string", None),
    "policy": Key("string", "pair"),
    "max_skew": Key("number", 0.02, gt=0.0),
    "max_age": Key("number", 0.2, gt=0.0),
    "frames_topic": Key("string", "/can/frames", empty_is_none=True),
}
CAN_TABLES = ("wheel", "steering", "joints")
REFERENCE_JOINTS: dict[str, JointSignal] = {"wheel": CounterSignal(), "steering": AngleSignal()}
KIND = {"counter": CounterSignal, "angle": AngleSignal}


def _signal_keys(kind: str, ref: JointSignal | None) -> dict[str, Key]:
    """The keys of one joint of ``kind``; defaults from the reference joint, else required."""

    def d(name: str, fallback: Any = REQUIRED) -> Any:
        return getattr(ref, name) if ref is not None else fallback

    if kind == "counter":
        return {
            "message": Key("string", d("message")),
            "signal": Key("string", d("signal")),
            "counts_per_rev": Key(
                "number", d("counts_per_rev"), gt=0.0, hint=" (encoder counts per revolution)"
            ),
            "gear_ratio": Key("number", d("gear_ratio", 1.0), gt=0.0),
            "counter_bits": Key("integer", None, ge=2),
        }
    return {
        "message": Key("string", d("message")),
        "signal": Key("string", d("signal")),
        "unit": Key("string", d("unit"), choices=tuple(ANGLE_UNITS)),
        "scale": Key("number", d("scale", 1.0), nonzero=True),
        "status_signal": Key("string", d("status_signal", None), empty_is_none=True),
        "status_ok": Key("integer", d("status_ok", 0)),
    }


def _joint(
    problems: Problems, path: KeyPath, t: dict, kind: str, ref: JointSignal | None, with_kind: bool
) -> JointSignal | None:
    keys = _signal_keys(kind, ref if ref is not None and ref.kind == kind else None)
    before = len(problems)
    values = read(problems, path, t, keys, extra=("kind",) if with_kind else ())
    return None if len(problems) > before else KIND[kind](**values)


def _can_joints(problems: Problems, can: dict, model: ModelParams) -> dict[str, JointSignal]:
    roles = model.joint_roles
    legacy = {r: can[r] for r in ("wheel", "steering") if r in can}
    general = table(problems, ("can", "joints"), can.get("joints")) or {}
    for role in legacy:
        if role not in roles:
            problems.add(
                ("can", role),
                f"is the tricycle's {role}; model {model.name} reads "
                f"[can.joints.<role>] for roles {list(roles)}",
            )
    for role in general:
        if role not in roles:
            problems.add(
                ("can", "joints"),
                f"unknown joint role {role!r} for model {model.name}; known: {list(roles)}",
            )
    out: dict[str, JointSignal] = {}
    for role in roles:
        ref = REFERENCE_JOINTS.get(role)
        if role in legacy and role in general:
            problems.add(
                ("can", "joints", role),
                f"{role} is given twice ([can.{role}] and [can.joints.{role}])",
            )
            continue
        if role in legacy:
            t = table(problems, ("can", role), legacy[role])
            if t is not None and ref is not None:
                joint = _joint(problems, ("can", role), t, ref.kind, ref, with_kind=False)
                if joint is not None:
                    out[role] = joint
            continue
        if role not in general:
            if ref is None:
                problems.add(
                    ("can", "joints"),
                    f"{role} is required for model {model.name} "
                    '(a table with kind = "counter" or "angle", message, signal, ...)',
                )
            else:
                out[role] = ref
            continue
        path = ("can", "joints", role)
        t = table(problems, path, general[role])
        if t is None:
            continue
        kind, error = Key("string", choices=tuple(KIND)).check(t.get("kind"))
        if "kind" not in t:
            problems.add(path, 'kind is required ("counter" or "angle")')
        elif error is not None:
            problems.add(path, f"kind {error}")
        else:
            joint = _joint(problems, path, t, kind, ref, with_kind=True)
            if joint is not None:
                out[role] = joint
    return out


def _bus(problems: Problems, can: dict) -> dict[str, Any]:
    bus = dict(DEFAULT_BUS)
    for key, value in can.items():
        if key in CAN_KEYS or key in CAN_TABLES:
            continue
        if isinstance(value, dict | list):
            problems.add(
                ("can",), f"{key} is passed to python-can and must be a plain value, got {value!r}"
            )
            continue
        bus[key] = value
    keys = {
        "interface": Key("string"),
        "channel": Key("string"),
        "bitrate": Key("integer", gt=0, hint=" (bit/s)"),
    }
    for name in ("interface", "bitrate"):
        _, error = keys[name].check(bus[name])
        if error is not None:
            problems.add(("can",), f"{name} {error}")
    channel = bus["channel"]
    if isinstance(channel, bool) or not isinstance(channel, str | int) or channel == "":
        problems.add(("can",), f"channel must be a string or an integer, got {channel!r}")
    return bus


def resolve(base_dir: Path, value: str) -> Path:
    """A path from the robot file: ``~`` expanded, relative to the robot file's folder."""
    path = Path(value).expanduser()
    return path if path.is_absolute() else (base_dir / path).resolve()


def check_can(
    given: Any, model: ModelParams | None, base_dir: Path
) -> tuple[CanSpec | None, Problems]:
    """``[can]`` into a CanSpec (None when it has problems, which are returned)."""
    problems = Problems()
    can = table(problems, ("can",), given)
    if can is None:
        return None, problems
    own = {k: v for k, v in can.items() if k in CAN_KEYS}
    values = read(problems, ("can",), own, CAN_KEYS)
    bus = _bus(problems, can)
    joints = _can_joints(problems, can, model) if model is not None else {}
    dbc = None
    if values.get("dbc") is not None:
        dbc = resolve(base_dir, values["dbc"])
        if not dbc.is_file():
            problems.add(("can",), f"dbc {values['dbc']!r}: no such file {dbc}")
    policies = ("pair", *(model.joint_roles if model else ()))
    if "policy" in values and model is not None and values["policy"] not in policies:
        problems.add(("can",), f"policy must be one of {list(policies)}, got {values['policy']!r}")
    topic = values.get("frames_topic")
    if topic is not None and not topic.startswith("/"):
        problems.add(("can",), f"frames_topic must start with '/', got {topic!r}")
    if problems:
        return None, problems
    return CanSpec(
        bus=bus,
        dbc=dbc,
        joints=joints,
        policy=values["policy"],
        max_skew=values["max_skew"],
        max_age=values["max_age"],
        frames_topic=topic,
    ), problems


# ------------------------------------------------------------------ [nav350]

_HEX8 = re.compile(r"[0-9A-Fa-f]{8}\Z")
NAV350_KEYS = {
    "host": Key("string", hint=" (the sensor's IP address or name)"),
    "port": Key("integer", None, ge=1, le=65535),
    "framing": Key("string", "cola-a", choices=tuple(DEFAULT_PORTS)),
    "access_level": Key("integer", 3, ge=0, le=255),
    "layer": Key("integer", 0, ge=0, le=65535),
    "frame_id": Key("string", "laser"),
    "pose_frame_id": Key("string", "map"),
    "connect_timeout": Key("number", 3.0, ge=0.01, le=120.0),
    "reply_timeout": Key("number", 5.0, ge=0.01, le=120.0),
    "startup_timeout": Key("number", 10.0, ge=0.01, le=300.0),
    "backoff_initial": Key("number", 0.1, ge=0.001, le=60.0),
    "backoff_max": Key("number", 1.0, ge=0.001, le=60.0),
    "scan_rate": Key("number", 8.0, ge=0.1, le=1000.0),
    "range_min": Key("number", 0.05, ge=0.0, le=1000.0),
    "range_max": Key("number", 250.0, ge=0.0, le=1000.0),
    "max_frame_bytes": Key("integer", 1 << 16, ge=64, le=1 << 24),
}


def check_nav350(given: Any) -> tuple[Nav350Config | None, Problems]:
    """``[nav350]`` into a Nav350Config (None when it has problems, which are returned)."""
    problems = Problems()
    nav = table(problems, ("nav350",), given)
    if nav is None:
        return None, problems
    p = ("nav350",)
    values = read(problems, p, nav, NAV350_KEYS, extra=("password",))
    password = nav.get("password", "F4724744")
    if isinstance(password, str) and _HEX8.match(password):
        values["password"] = int(password, 16)
    else:
        problems.add(
            p, f"password must be 8 hex digits in a string, e.g. 'F4724744', got {password!r}"
        )
    if values.get("port") is None and "framing" in values:
        values["port"] = DEFAULT_PORTS[values["framing"]]
    lo, hi = values.get("range_min"), values.get("range_max")
    if lo is not None and hi is not None and hi <= lo:
        problems.add(p, f"range_max {hi} must exceed range_min {lo}")
    lo, hi = values.get("backoff_initial"), values.get("backoff_max")
    if lo is not None and hi is not None and hi < lo:
        problems.add(p, f"backoff_max {hi} must not be below backoff_initial {lo}")
    if problems:
        return None, problems
    return Nav350Config(**values), problems


# ------------------------------------------------------------------ [agent]

AGENT_KEYS = {
    "state_dir": Key("string", "/var/lib/selfcal"),
    "log_dir": Key("string", None),
    "disk_budget_mb": Key("number", 2000.0, gt=0.0),
    "segment_s": Key("number", 60.0, gt=0.0),
    "flush_s": Key("number", 1.0, gt=0.0),
    "calibrate_on_startup": Key("bool", False),
    "window_margin_s": Key("number", 5.0, ge=0.0),
    "max_request_s": Key("number", 1800.0, gt=0.0),
    "worker_nice": Key("integer", 10, ge=0, le=19),
    "worker_timeout_s": Key("number", 600.0, gt=0.0),
}
DETECTOR_KEYS = {
    "max_speed": Key("number", 0.4, gt=0.0),
    "min_turns": Key("number", 1.0, gt=0.0),
    "min_travel": Key("number", 10.0, gt=0.0),
    "min_radius_ratio": Key("number", 2.0, gt=1.0),
    "min_steady_change": Key("number", 0.03, ge=0.0),
    "radius_tolerance": Key("number", 0.2, ge=0.0),
    "max_radius": Key("number", 8.0, gt=0.0),
    "min_radius": Key("number", 0.2, gt=0.0),
    "max_pause": Key("number", 2.0, gt=0.0),
    "max_reversal_travel": Key("number", 2.0, gt=0.0),
    "chunk_length": Key("number", 0.2, gt=0.0),
    "chunk_angle": Key("number", 0.5, gt=0.0),
}
GATES_KEYS = {
    "max_rejected_fraction": Key("number", 0.3, ge=0.0, le=1.0),
    "min_cost_reduction": Key("number", 0.0, ge=0.0, le=1.0),
    "max_jump_sigma": Key("number", 6.0, gt=0.0),
    "min_cost_gain_for_jump": Key("number", 0.5, ge=0.0),
}


def check_agent(
    given: Any, model: ModelParams | None, base_dir: Path, problems: Problems, warnings: list[str]
) -> AgentSpec:
    """``[agent]`` with its sub-tables, paths resolved (defaults where it has problems)."""
    agent = table(problems, ("agent",), given) or {}
    values = read(problems, ("agent",), agent, AGENT_KEYS, extra=("detector", "gates", "watch"))
    detector = table(problems, ("agent", "detector"), agent.get("detector")) or {}
    det = DetectorSpec(**read(problems, ("agent", "detector"), detector, DETECTOR_KEYS))
    if det.min_radius >= det.max_radius:
        problems.add(("agent", "detector"), "min_radius must be < max_radius")
    gates_t = table(problems, ("agent", "gates"), agent.get("gates")) or {}
    gates = read(problems, ("agent", "gates"), gates_t, GATES_KEYS, extra=("max_sigma",))
    sigma_t = table(problems, ("agent", "gates", "max_sigma"), gates_t.get("max_sigma")) or {}
    sigma = {}
    if model is not None:
        sigma = _angles(
            problems, warnings, ("agent", "gates", "max_sigma"), sigma_t, model, positive_only=True
        )
    state = resolve(base_dir, values.get("state_dir", AGENT_KEYS["state_dir"].default))
    log_dir = values.get("log_dir")
    values["state_dir"] = state
    values["log_dir"] = state / "logs" if log_dir is None else resolve(base_dir, log_dir)
    fields = {k: values.get(k, AGENT_KEYS[k].default) for k in AGENT_KEYS}
    fields.update(state_dir=values["state_dir"], log_dir=values["log_dir"])
    watch = check_watch(problems, warnings, agent.get("watch"), model, _angles)
    gates_spec = GatesSpec(**gates, max_sigma=sigma)
    return AgentSpec(**fields, detector=det, gates=gates_spec, watch=watch)


# ------------------------------------------------------------------ [zenoh]

ENDPOINT = re.compile(r"[a-z][a-z0-9+-]*/(\[[0-9A-Fa-f:.]+\]|[^/\s:\[\]]+):(\d{1,5})([?#].*)?\Z")
ZENOH_KEYS = {
    "mode": Key("string", "peer", choices=("peer", "client", "router")),
    "listen": Key("strings", ("tcp/127.0.0.1:7447",)),
    "connect": Key("strings", ()),
    "config": Key("string", None),
    "multicast_scouting": Key("bool", False),
}


def check_zenoh(given: Any, base_dir: Path, problems: Problems) -> ZenohSpec:
    """``[zenoh]``: mode, endpoints ``proto/host:port``, a JSON5 config file that exists."""
    z = table(problems, ("zenoh",), given) or {}
    values = read(problems, ("zenoh",), z, ZENOH_KEYS)
    for key in ("listen", "connect"):
        for i, endpoint in enumerate(values.get(key, ())):
            m = ENDPOINT.match(endpoint)
            if m is None or int(m.group(2)) > 65535:
                problems.add(
                    ("zenoh",),
                    f"{key}[{i}] must look like proto/host:port "
                    f"(e.g. tcp/127.0.0.1:7447), got {endpoint!r}",
                )
    if values.get("config") is not None:
        path = resolve(base_dir, values["config"])
        if not path.is_file():
            problems.add(("zenoh",), f"config {values['config']!r}: no such file {path}")
        values["config"] = path
    fields = {k: values.get(k, ZENOH_KEYS[k].default) for k in ZENOH_KEYS}
    return ZenohSpec(**fields)


# ------------------------------------------------------------------ the whole file


def check_robot(doc: dict[str, Any], base_dir: Path, path: Path | None = None) -> RobotSpec:
    """Validate a parsed robot file; RobotFileError lists every problem, one per line."""
    problems = Problems()
    warnings: list[str] = []
    if not isinstance(doc, dict):
        raise RobotFileError(f"a robot file is a TOML document, got {type(doc).__name__}")
    for key in doc:
        if key not in SECTIONS:
            problems.append(f"unknown section [{key}]; known: {sorted(SECTIONS)}")
    if "robot" not in doc:
        problems.add(("robot",), "section is required")
    robot = (
        read(
            problems,
            ("robot",),
            table(problems, ("robot",), doc.get("robot")) or {},
            {"id": Key("string"), "model": Key("string")},
        )
        if "robot" in doc
        else {}
    )
    model = None
    if "model" in robot:
        try:
            model = model_params(robot["model"])
        except ValueError as exc:
            problems.add(("robot",), f"model: {exc}")

    joints: dict[str, str] = {}
    initial: dict[str, float] = {}
    bounds: dict[str, float] = {}
    if model is not None:
        if "joints" not in doc:
            problems.add(("joints",), "section is required")
        else:
            jt = table(problems, ("joints",), doc.get("joints")) or {}
            keys = {r: Key("string", hint=f" for model {model.name}") for r in model.joint_roles}
            joints = read(problems, ("joints",), jt, keys)
        initial, bounds = _initial_and_bounds(problems, warnings, doc, model)
    topics = _topics(problems, doc)
    calibration: dict[str, Any] = {}
    try:
        calibration = calibration_overrides(doc.get("calibration"))
    except RobotFileError as exc:
        problems.extend(str(exc).splitlines())
    can = nav350 = None
    if "can" in doc:
        can, more = check_can(doc["can"], model, base_dir)
        problems.extend(more)
    if "nav350" in doc:
        nav350, more = check_nav350(doc["nav350"])
        problems.extend(more)
    agent = check_agent(doc.get("agent"), model, base_dir, problems, warnings)
    zenoh = check_zenoh(doc.get("zenoh"), base_dir, problems)
    if problems:
        raise RobotFileError("\n".join(problems), list(problems))
    assert model is not None
    section_names = ("nav350", "can", "calibration", "agent", "zenoh")
    sections: dict[str, dict[str, Any]] = {k: doc[k] for k in section_names if k in doc}
    return RobotSpec(
        robot_id=robot["id"],
        model=model.name,
        joints=joints,
        initial=initial,
        bounds=bounds,
        topics=topics,
        sections=sections,
        calibration=calibration,
        can=can,
        nav350=nav350,
        agent=agent,
        zenoh=zenoh,
        warnings=warnings,
        path=path,
        base_dir=base_dir,
    )
