"""The CAN driver's ``[can]`` section: python-can Bus arguments, the DBC, one signal per
joint role (a ``CounterSignal`` for a wheel, an ``AngleSignal`` for steering).

Typed models (``contract.schema``); defaults describe the reference tricycle
(``drivers/can/reference.dbc``). ``check_can`` validates a raw table for a model's joint
roles; the agent calls it when it loads a robot file.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, ClassVar, Literal

from pydantic import Field, ValidationInfo, field_validator

from contract.params import ModelParams
from contract.schema import (
    Number,
    OptionalText,
    Problems,
    Section,
    Text,
    check,
    hint,
    resolve,
    table,
)

ANGLE_UNITS = {"deg": math.pi / 180.0, "rad": 1.0}
DEFAULT_BUS: dict[str, Any] = {"interface": "socketcan", "channel": "can0", "bitrate": 500_000}
KeyPath = tuple[str, ...]


class CounterSignal(Section):
    """A cumulative wheel encoder: a raw counter signal, wrapping at ``counter_bits`` bits."""

    kind: ClassVar[str] = "counter"
    message: Text
    signal: Text
    counts_per_rev: Number = Field(  # per motor revolution
        gt=0.0, json_schema_extra=hint(" (encoder counts per revolution)")
    )
    gear_ratio: Number = Field(1.0, gt=0.0)  # motor revolutions per wheel revolution
    counter_bits: int | None = Field(None, ge=2)  # None: the DBC signal's length

    @property
    def rad_per_count(self) -> float:
        return 2.0 * math.pi / (self.counts_per_rev * self.gear_ratio)


class AngleSignal(Section):
    """An angle: the DBC's physical value in ``unit``, times ``scale``; optional status."""

    kind: ClassVar[str] = "angle"
    message: Text
    signal: Text
    unit: Literal["deg", "rad"]
    scale: Number = 1.0  # e.g. -1 for a sensor counting the other way
    status_signal: OptionalText = None
    status_ok: int = 0

    @field_validator("scale")
    @classmethod
    def _nonzero(cls, value: float) -> float:
        if value == 0:
            raise ValueError("must not be zero")
        return value

    @property
    def rad_per_unit(self) -> float:
        return ANGLE_UNITS[self.unit] * self.scale


JointSignal = CounterSignal | AngleSignal
KINDS: dict[str, type[CounterSignal] | type[AngleSignal]] = {
    "counter": CounterSignal,
    "angle": AngleSignal,
}
# The reference tricycle's joints: the defaults of [can.wheel] and [can.steering].
REFERENCE_JOINTS: dict[str, JointSignal] = {
    "wheel": CounterSignal(
        message="TractionTPDO1", signal="PositionActual", counts_per_rev=8192.0, gear_ratio=20.0
    ),
    "steering": AngleSignal(
        message="SteeringTPDO1", signal="SteeringAngle", unit="deg", status_signal="SteeringStatus"
    ),
}


class CanConfig(Section):
    """``[can]``: python-can Bus arguments, the DBC, and one signal per joint role."""

    bus: dict[str, Any] = Field(default_factory=lambda: dict(DEFAULT_BUS))
    dbc: Path | None = None  # None: the driver's reference DBC
    joints: dict[str, JointSignal] = Field(default_factory=lambda: dict(REFERENCE_JOINTS))
    policy: Text = "pair"  # "pair" (all joints fresh within max_skew) or a joint role
    max_skew: Number = Field(0.02, gt=0.0)  # s: readings this close make one sample
    max_age: Number = Field(0.2, gt=0.0)  # s: a joint older than this is stale
    frames_topic: OptionalText = "/can/frames"

    @field_validator("dbc", mode="before")
    @classmethod
    def _dbc_file(cls, value: object, info: ValidationInfo) -> object:
        if not isinstance(value, str):
            return value
        path = resolve(Path((info.context or {}).get("base_dir") or Path.cwd()), value)
        if not path.is_file():
            raise ValueError(f"{value!r}: no such file {path}")
        return path

    @field_validator("frames_topic")
    @classmethod
    def _topic(cls, value: str | None) -> str | None:
        if value is not None and not value.startswith("/"):
            raise ValueError(f"must start with '/', got {value!r}")
        return value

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

    def with_bus(self, **kwargs: Any) -> CanConfig:
        return self.model_copy(update={"bus": {**self.bus, **kwargs}})


OWN_KEYS = tuple(k for k in CanConfig.model_fields if k not in ("bus", "joints"))
JOINT_TABLES = ("wheel", "steering", "joints")


def _joint(
    problems: Problems, path: KeyPath, t: dict[str, Any], kind: str, general: bool
) -> JointSignal | None:
    """One joint's table; a reference role of the same kind takes the reference defaults."""
    ref = REFERENCE_JOINTS.get(path[-1])
    defaults = ref.model_dump() if ref is not None and ref.kind == kind else None
    extra = ("kind",) if general else ()
    return check(KINDS[kind], problems, path, t, extra=extra, defaults=defaults)


def _joints(problems: Problems, can: dict[str, Any], model: ModelParams) -> dict[str, JointSignal]:
    roles = model.joint_roles
    legacy: dict[str, Any] = {r: can[r] for r in ("wheel", "steering") if r in can}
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
        path: KeyPath = ("can", "joints", role)
        if role in legacy and role in general:
            problems.add(path, f"{role} is given twice ([can.{role}] and [can.joints.{role}])")
            continue
        if role in legacy:
            t = table(problems, ("can", role), legacy[role])
            joint = None if t is None or ref is None else _joint(
                problems, ("can", role), t, ref.kind, general=False
            )
        elif role not in general:
            if ref is None:
                problems.add(
                    ("can", "joints"),
                    f"{role} is required for model {model.name} "
                    '(a table with kind = "counter" or "angle", message, signal, ...)',
                )
            joint = ref
        else:
            t = table(problems, path, general[role])
            joint = None if t is None else _general_joint(problems, path, t)
        if joint is not None:
            out[role] = joint
    return out


def _general_joint(problems: Problems, path: KeyPath, t: dict[str, Any]) -> JointSignal | None:
    kind = t.get("kind")
    if "kind" not in t:
        problems.add(path, 'kind is required ("counter" or "angle")')
    elif not isinstance(kind, str) or kind not in KINDS:
        problems.add(path, f"kind must be one of {list(KINDS)}, got {kind!r}")
    else:
        return _joint(problems, path, t, kind, general=True)
    return None


def _bus(problems: Problems, can: dict[str, Any]) -> dict[str, Any]:
    """python-can's arguments: every key the section does not own, over the defaults."""
    bus = dict(DEFAULT_BUS)
    for key, value in can.items():
        if key in OWN_KEYS or key in JOINT_TABLES:
            continue
        if isinstance(value, dict | list):
            problems.add(
                ("can",), f"{key} is passed to python-can and must be a plain value, got {value!r}"
            )
            continue
        bus[key] = value
    check(BusArguments, problems, ("can",), {k: bus[k] for k in ("interface", "bitrate")})
    channel = bus["channel"]
    if isinstance(channel, bool) or not isinstance(channel, str | int) or channel == "":
        problems.add(("can",), f"channel must be a string or an integer, got {channel!r}")
    return bus


class BusArguments(Section):
    """The python-can arguments the driver checks (the others pass through as given)."""

    interface: Text
    bitrate: int = Field(gt=0)  # bit/s


def check_can(
    given: Any, model: ModelParams | None, base_dir: Path
) -> tuple[CanConfig | None, Problems]:
    """``[can]`` into a CanConfig (None when it has problems, which are returned)."""
    problems = Problems()
    can = table(problems, ("can",), given)
    if can is None:
        return None, problems
    own = {k: v for k, v in can.items() if k in OWN_KEYS}
    config = check(CanConfig, problems, ("can",), own, context={"base_dir": base_dir})
    bus = _bus(problems, can)
    joints = _joints(problems, can, model) if model is not None else {}
    policies = ("pair", *(model.joint_roles if model else ()))
    if config is not None and model is not None and config.policy not in policies:
        problems.add(("can",), f"policy must be one of {list(policies)}, got {config.policy!r}")
    if problems or config is None:
        return None, problems
    return config.model_copy(update={"bus": bus, "joints": joints}), problems
