"""Validation of what the fleet sends the agent: trigger payloads and history parameters.

Pure functions: bytes or strings in, typed requests out, ``TriggerRefused`` / ``ValueError``
with a reason a person can act on. Nothing here touches Zenoh.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from datetime import datetime
from typing import Any, Literal

from agent.argtypes import within
from agent.times import parse_iso

SCHEMA = 1
MAX_REQUEST_BYTES = 1024
DEFAULT_MAX_SECONDS = 3600.0
MAX_ID_LENGTH = 128
MAX_HISTORY_LIMIT = 1000
Action = Literal["calibrate", "arm", "cancel", "apply"]
# Each action's fields besides "action" (and an optional "schema": 1).
ACTIONS: dict[str, tuple[str, ...]] = {
    "calibrate": ("seconds",),
    "arm": (),
    "cancel": (),
    "apply": ("id",),
}


class TriggerRefused(ValueError):
    """A trigger request that is malformed or out of limits; ``reason`` says why."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


@dataclass(frozen=True)
class TriggerRequest:
    """A valid trigger: ``seconds`` for calibrate, ``id`` for apply, else neither."""

    action: Action
    seconds: float | None = None
    id: str | None = None

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"schema": SCHEMA, "action": self.action}
        if self.seconds is not None:
            out["seconds"] = self.seconds
        if self.id is not None:
            out["id"] = self.id
        return out

    def encode(self) -> bytes:
        return json.dumps(self.to_dict()).encode()


@dataclass(frozen=True)
class TriggerReply:
    """The agent's answer: accepted or not, why, and the job that will report progress."""

    accepted: bool
    reason: str = ""
    job: str | None = None

    def to_dict(self) -> dict[str, Any]:
        return {"schema": SCHEMA, "accepted": self.accepted, "reason": self.reason,
                "job": self.job}


def _no_constants(name: str) -> float:
    raise TriggerRefused(f"not JSON: {name} is not a number")


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise TriggerRefused(f"field {key!r} given twice")
        out[key] = value
    return out


def _decode(payload: bytes | str | None, max_bytes: int) -> dict[str, Any]:
    if payload is None or len(payload) == 0:
        raise TriggerRefused('empty request: send a JSON object such as {"action": "arm"}')
    if len(payload) > max_bytes:
        raise TriggerRefused(f"request too large: {len(payload)} bytes > {max_bytes}")
    if isinstance(payload, bytes | bytearray | memoryview):
        try:
            payload = bytes(payload).decode("utf-8")
        except UnicodeDecodeError:
            raise TriggerRefused("not JSON: the request is not UTF-8 text") from None
    try:
        data = json.loads(payload, parse_constant=_no_constants, object_pairs_hook=_no_duplicates)
    except (ValueError, RecursionError) as exc:
        if isinstance(exc, TriggerRefused):
            raise
        raise TriggerRefused(f"not JSON: {exc}") from None
    if not isinstance(data, dict):
        raise TriggerRefused(f"the request must be a JSON object, got {type(data).__name__}")
    return data


def _seconds(value: Any, max_seconds: float) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise TriggerRefused(f"seconds must be a number, got {json.dumps(value)}")
    try:
        seconds = float(value)
    except OverflowError:
        seconds = math.inf
    if not within(seconds, 0.0, max_seconds, strict_low=True):
        raise TriggerRefused(f"seconds must be in (0, {max_seconds:g}], got {value!r}")
    return seconds


def _id(value: Any) -> str:
    if not isinstance(value, str) or not value.strip():
        raise TriggerRefused(f"id must be a non-empty string, got {json.dumps(value)}")
    if len(value) > MAX_ID_LENGTH or not value.isprintable() or value != value.strip():
        raise TriggerRefused(
            f"id must be printable, without surrounding spaces, at most {MAX_ID_LENGTH} characters"
        )
    return value


def parse_trigger(
    payload: bytes | str | None,
    *,
    max_seconds: float = DEFAULT_MAX_SECONDS,
    max_bytes: int = MAX_REQUEST_BYTES,
) -> TriggerRequest:
    """Parse a trigger payload or raise ``TriggerRefused``.

    A JSON object of at most ``max_bytes``: ``{"action": "calibrate", "seconds": N}`` with N
    in (0, max_seconds], ``{"action": "arm"}``, ``{"action": "cancel"}`` or ``{"action":
    "apply", "id": ID}``; an optional ``"schema": 1``; no other field.
    """
    data = _decode(payload, max_bytes)
    if "schema" in data:
        schema = data.pop("schema")
        if isinstance(schema, bool) or schema != SCHEMA:
            raise TriggerRefused(f"unsupported schema {json.dumps(schema)} (this agent speaks 1)")
    if "action" not in data:
        raise TriggerRefused(f"missing field 'action' (one of {', '.join(ACTIONS)})")
    action = data.pop("action")
    if not isinstance(action, str):
        raise TriggerRefused(f"action must be a string, got {json.dumps(action)}")
    if action not in ACTIONS:
        raise TriggerRefused(f"unknown action {action!r} (one of {', '.join(ACTIONS)})")
    fields = ACTIONS[action]
    for key in data:
        if key not in fields:
            allowed = ", ".join(fields) if fields else "no other field"
            raise TriggerRefused(f"unknown field {key!r} for action {action!r} ({allowed})")
    for key in fields:
        if key not in data:
            raise TriggerRefused(f"action {action!r} needs field {key!r}")
    if action == "calibrate":
        return TriggerRequest("calibrate", seconds=_seconds(data["seconds"], max_seconds))
    if action == "apply":
        return TriggerRequest("apply", id=_id(data["id"]))
    return TriggerRequest(action)  # type: ignore[arg-type]


def parse_time(text: str) -> datetime:
    """An ISO 8601 instant; naive times are taken as UTC. Raises ValueError."""
    try:  # a "+" of an offset arrives as a space from the selector's URL-style parameters
        return parse_iso(text.replace(" ", "+"))
    except ValueError:
        raise ValueError(f"since must be an ISO 8601 time, got {text!r}") from None


def parse_history_parameters(
    parameters: Mapping[str, str],
) -> tuple[int | None, datetime | None]:
    """``limit`` (1..1000) and ``since`` (ISO 8601) from a selector's parameters.

    Names starting with ``_`` are zenoh's own and ignored; any other name is refused.
    """
    limit: int | None = None
    since: datetime | None = None
    for key, value in parameters.items():
        if key.startswith("_"):
            continue
        if key == "limit":
            if not re.fullmatch(r"[0-9]{1,6}", value) or not 1 <= int(value) <= MAX_HISTORY_LIMIT:
                raise ValueError(
                    f"limit must be an integer in 1..{MAX_HISTORY_LIMIT}, got {value!r}"
                )
            limit = int(value)
        elif key == "since":
            since = parse_time(value)
        else:
            raise ValueError(f"unknown parameter {key!r} (limit, since)")
    return limit, since
