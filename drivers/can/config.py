"""The CAN driver's configuration: the validated ``[can]`` model, the reference DBC, and
the check of the configured messages and signals against a DBC.

The robot file's ``[can]`` section is validated when the file is loaded into a
``drivers.can.section.CanConfig``: python-can Bus arguments, the DBC path,
and one signal per joint role. Defaults describe the reference tricycle.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cantools
from cantools.database import Database

from contract.params import model_params
from contract.robotfile import RobotFileError
from drivers.can.section import DEFAULT_BUS, AngleSignal, CanConfig, CounterSignal, check_can

REFERENCE_DBC = Path(__file__).with_name("reference.dbc")
DIFFERENTIAL_DBC = Path(__file__).with_name("differential.dbc")

__all__ = [
    "DEFAULT_BUS",
    "DIFFERENTIAL_DBC",
    "REFERENCE_DBC",
    "AngleSignal",
    "CanConfig",
    "CounterSignal",
    "dbc_path",
    "load_dbc",
    "parse_can_section",
]


def parse_can_section(
    table: dict[str, Any], base_dir: str | Path | None = None, model: str = "tricycle"
) -> CanConfig:
    """Validate a raw ``[can]`` table for ``model`` (the loader does this for robot files);
    a relative ``dbc`` is taken from ``base_dir`` (default: the current directory)."""
    base = Path.cwd() if base_dir is None else Path(base_dir).resolve()
    config, problems = check_can(table, model_params(model), base)
    if config is None:
        raise RobotFileError("\n".join(problems), list(problems))
    return with_dbc(config)


def with_dbc(config: CanConfig) -> CanConfig:
    """The config with its DBC path filled in (None: the reference DBC)."""
    return config if config.dbc is not None else config.model_copy(update={"dbc": REFERENCE_DBC})


def dbc_path(config: CanConfig) -> Path:
    return REFERENCE_DBC if config.dbc is None else config.dbc


def _signal(db: Database, where: str, message: str, signal: str, what: str = "signal") -> Any:
    try:
        msg = db.get_message_by_name(message)
    except KeyError:
        names = sorted(m.name for m in db.messages)
        raise RobotFileError(
            f"{where} message {message!r} not in the DBC; messages: {names}"
        ) from None
    try:
        return msg.get_signal_by_name(signal)
    except KeyError:
        names = sorted(s.name for s in msg.signals)
        raise RobotFileError(
            f"{where} {what} {signal!r} not in message {message}; signals: {names}"
        ) from None


def _where(config: CanConfig, role: str) -> str:
    legacy = role in ("wheel", "steering") and set(config.roles) == {"wheel", "steering"}
    return f"[can.{role}]" if legacy else f"[can.joints.{role}]"


def load_dbc(config: CanConfig) -> Database:
    """Load the DBC and check that every joint's message and signals exist in it."""
    path = dbc_path(config)
    try:
        db = cantools.database.load_file(str(path), database_format="dbc")
    except FileNotFoundError:
        raise RobotFileError(f"[can] dbc: no such file {path}") from None
    except Exception as exc:  # noqa: BLE001 - cantools raises many parse error types
        raise RobotFileError(f"[can] dbc: {path} is not a valid DBC file: {exc}") from None
    if not isinstance(db, Database):  # load_file may also return a diagnostics database
        raise RobotFileError(f"[can] dbc: {path} is not a CAN database")
    for role, joint in config.joints.items():
        where = _where(config, role)
        sig = _signal(db, where, joint.message, joint.signal)
        if isinstance(joint, CounterSignal):
            if sig.is_float:
                raise RobotFileError(
                    f"{where} signal {joint.signal} is a float; a counter is needed"
                )
            if joint.counter_bits is not None and joint.counter_bits > sig.length:
                raise RobotFileError(
                    f"{where} counter_bits {joint.counter_bits} exceeds the {sig.length}-bit "
                    f"signal {joint.signal}"
                )
        elif joint.status_signal is not None:
            _signal(db, where, joint.message, joint.status_signal, "status_signal")
    return db
