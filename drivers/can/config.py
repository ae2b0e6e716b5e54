"""Validate the robot file's ``[can]`` section into a CanConfig, with errors naming the key.

Keys selfcal reads itself: ``dbc``, ``policy``, ``max_skew``, ``max_age``, ``frames_topic``
and the sub-tables ``[can.wheel]`` and ``[can.steering]``. Every other key (``interface``,
``channel``, ``bitrate``, ``host``, ``port``, ...) is a python-can Bus argument and passed
through unchanged. Defaults describe the reference robot (``reference.dbc``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import cantools
from cantools.database import Database

REFERENCE_DBC = Path(__file__).with_name("reference.dbc")
POLICIES = ("pair", "wheel", "steering")
STEERING_UNITS = {"deg": math.pi / 180.0, "rad": 1.0}
OWN_KEYS = ("dbc", "policy", "max_skew", "max_age", "frames_topic", "wheel", "steering")
DEFAULT_BUS: dict[str, Any] = {"interface": "socketcan", "channel": "can0", "bitrate": 500_000}


class CanConfigError(ValueError):
    """An invalid ``[can]`` section or DBC; the message names the key."""


@dataclass(frozen=True)
class WheelSignal:
    """The wheel encoder: a raw counter signal, wrapping at ``counter_bits`` bits."""

    message: str = "TractionTPDO1"
    signal: str = "PositionActual"
    counts_per_rev: float = 8192.0  # per motor revolution
    gear_ratio: float = 20.0  # motor revolutions per wheel revolution
    counter_bits: int | None = None  # None: the DBC signal's length

    @property
    def rad_per_count(self) -> float:
        return 2.0 * math.pi / (self.counts_per_rev * self.gear_ratio)


@dataclass(frozen=True)
class SteeringSignal:
    """The steering angle: the DBC's physical value in ``unit``, times ``scale``."""

    message: str = "SteeringTPDO1"
    signal: str = "SteeringAngle"
    unit: str = "deg"
    scale: float = 1.0  # e.g. -1 for a sensor counting the other way
    status_signal: str | None = "SteeringStatus"
    status_ok: int = 0

    @property
    def rad_per_unit(self) -> float:
        return STEERING_UNITS[self.unit] * self.scale


@dataclass(frozen=True)
class CanConfig:
    """Bus arguments for python-can, the DBC and how to read each joint from it."""

    bus: dict[str, Any] = field(default_factory=lambda: dict(DEFAULT_BUS))
    dbc: Path = REFERENCE_DBC
    wheel: WheelSignal = WheelSignal()
    steering: SteeringSignal = SteeringSignal()
    policy: str = "pair"
    max_skew: float = 0.02  # s: wheel and steering stamps this close make one sample
    max_age: float = 0.2  # s: a joint older than this is stale
    frames_topic: str | None = "/can/frames"

    def with_bus(self, **kwargs: Any) -> CanConfig:
        return replace(self, bus={**self.bus, **kwargs})


def _positive(where: str, key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise CanConfigError(f"{where} {key} must be a number, got {value!r}")
    if not math.isfinite(value) or value <= 0:
        raise CanConfigError(f"{where} {key} must be positive and finite, got {value!r}")
    return float(value)


def _name(where: str, key: str, value: Any) -> str:
    if not isinstance(value, str) or not value:
        raise CanConfigError(f"{where} {key} must be a non-empty string, got {value!r}")
    return value


def _check_keys(where: str, table: dict, known: tuple[str, ...]) -> None:
    for key in table:
        if key not in known:
            raise CanConfigError(f"{where} unknown key {key!r}; known: {list(known)}")


def _sub(table: dict, key: str) -> dict:
    value = table.get(key, {})
    if not isinstance(value, dict):
        raise CanConfigError(f"[can.{key}] must be a table")
    return value


def _wheel(t: dict) -> WheelSignal:
    w = "[can.wheel]"
    _check_keys(w, t, ("message", "signal", "counts_per_rev", "gear_ratio", "counter_bits"))
    d = WheelSignal()
    bits = t.get("counter_bits")
    if bits is not None and (isinstance(bits, bool) or not isinstance(bits, int) or bits < 2):
        raise CanConfigError(f"{w} counter_bits must be an integer >= 2, got {bits!r}")
    return WheelSignal(
        message=_name(w, "message", t.get("message", d.message)),
        signal=_name(w, "signal", t.get("signal", d.signal)),
        counts_per_rev=_positive(w, "counts_per_rev", t.get("counts_per_rev", d.counts_per_rev)),
        gear_ratio=_positive(w, "gear_ratio", t.get("gear_ratio", d.gear_ratio)),
        counter_bits=bits,
    )


def _steering(t: dict) -> SteeringSignal:
    w = "[can.steering]"
    _check_keys(w, t, ("message", "signal", "unit", "scale", "status_signal", "status_ok"))
    d = SteeringSignal()
    unit = t.get("unit", d.unit)
    if unit not in STEERING_UNITS:
        raise CanConfigError(f"{w} unit must be one of {list(STEERING_UNITS)}, got {unit!r}")
    scale = t.get("scale", d.scale)
    if isinstance(scale, bool) or not isinstance(scale, int | float) or not math.isfinite(scale):
        raise CanConfigError(f"{w} scale must be a finite number, got {scale!r}")
    if scale == 0:
        raise CanConfigError(f"{w} scale must not be zero")
    status = t.get("status_signal", d.status_signal)
    if status == "":
        status = None  # an empty name switches the status check off
    if status is not None:
        _name(w, "status_signal", status)
    ok = t.get("status_ok", d.status_ok)
    if isinstance(ok, bool) or not isinstance(ok, int):
        raise CanConfigError(f"{w} status_ok must be an integer, got {ok!r}")
    return SteeringSignal(
        message=_name(w, "message", t.get("message", d.message)),
        signal=_name(w, "signal", t.get("signal", d.signal)),
        unit=unit,
        scale=float(scale),
        status_signal=status,
        status_ok=ok,
    )


def _bus_args(table: dict) -> dict[str, Any]:
    bus = dict(DEFAULT_BUS)
    for key, value in table.items():
        if key in OWN_KEYS:
            continue
        if not isinstance(value, str | int | float | bool):
            raise CanConfigError(
                f"[can] {key} is passed to python-can and must be a plain value, got {value!r}"
            )
        bus[key] = value
    _name("[can]", "interface", bus["interface"])
    if not isinstance(bus["channel"], str | int) or isinstance(bus["channel"], bool):
        raise CanConfigError(f"[can] channel must be a string or integer, got {bus['channel']!r}")
    bitrate = bus.get("bitrate")
    if isinstance(bitrate, bool) or not isinstance(bitrate, int) or bitrate <= 0:
        raise CanConfigError(f"[can] bitrate must be a positive integer (bit/s), got {bitrate!r}")
    return bus


def parse_can_section(table: dict[str, Any], base_dir: str | Path | None = None) -> CanConfig:
    """Validate a raw ``[can]`` table; a relative ``dbc`` path is taken from ``base_dir``."""
    if not isinstance(table, dict):
        raise CanConfigError("[can] must be a table")
    d = CanConfig()
    dbc = d.dbc
    if "dbc" in table:
        dbc = Path(_name("[can]", "dbc", table["dbc"]))
        if not dbc.is_absolute() and base_dir is not None:
            dbc = Path(base_dir) / dbc
    policy = table.get("policy", d.policy)
    if policy not in POLICIES:
        raise CanConfigError(f"[can] policy must be one of {list(POLICIES)}, got {policy!r}")
    frames_topic = table.get("frames_topic", d.frames_topic)
    if frames_topic == "":
        frames_topic = None  # an empty topic keeps no raw frames
    if frames_topic is not None and (
        not isinstance(frames_topic, str) or not frames_topic.startswith("/")
    ):
        raise CanConfigError(f"[can] frames_topic must start with '/', got {frames_topic!r}")
    return CanConfig(
        bus=_bus_args(table),
        dbc=dbc,
        wheel=_wheel(_sub(table, "wheel")),
        steering=_steering(_sub(table, "steering")),
        policy=policy,
        max_skew=_positive("[can]", "max_skew", table.get("max_skew", d.max_skew)),
        max_age=_positive("[can]", "max_age", table.get("max_age", d.max_age)),
        frames_topic=frames_topic,
    )


def _signal(db: Database, where: str, message: str, signal: str, what: str = "signal") -> Any:
    try:
        msg = db.get_message_by_name(message)
    except KeyError:
        names = sorted(m.name for m in db.messages)
        raise CanConfigError(
            f"{where} message {message!r} not in the DBC; messages: {names}"
        ) from None
    try:
        return msg.get_signal_by_name(signal)
    except KeyError:
        names = sorted(s.name for s in msg.signals)
        raise CanConfigError(
            f"{where} {what} {signal!r} not in message {message}; signals: {names}"
        ) from None


def load_dbc(config: CanConfig) -> Database:
    """Load the DBC and check that the configured messages and signals exist in it."""
    try:
        db = cantools.database.load_file(str(config.dbc), database_format="dbc")
    except FileNotFoundError:
        raise CanConfigError(f"[can] dbc: no such file {config.dbc}") from None
    except Exception as exc:  # noqa: BLE001 - cantools raises many parse error types
        raise CanConfigError(f"[can] dbc: {config.dbc} is not a valid DBC file: {exc}") from None
    w, s = config.wheel, config.steering
    wheel = _signal(db, "[can.wheel]", w.message, w.signal)
    if wheel.is_float:
        raise CanConfigError(f"[can.wheel] signal {w.signal} is a float; a counter is needed")
    if w.counter_bits is not None and w.counter_bits > wheel.length:
        raise CanConfigError(
            f"[can.wheel] counter_bits {w.counter_bits} exceeds the {wheel.length}-bit "
            f"signal {w.signal}"
        )
    _signal(db, "[can.steering]", s.message, s.signal)
    if s.status_signal is not None:
        _signal(db, "[can.steering]", s.message, s.status_signal, "status_signal")
    return db
