"""The agent's public Zenoh interface: its key space and ``FleetInterface``.

Keys, for robot R (its ``[robot] id``, one key chunk); every payload is JSON with
``"schema": 1`` and ``"robot": R``:

- ``selfcal/R/status``: put by ``publish_status``; a queryable answers the latest.
- ``selfcal/R/calibration``: put by ``publish_calibration`` when a job ends; a queryable
  answers the calibration in force (``current()``).
- ``selfcal/R/calibration/history``: a queryable, ``?limit=N;since=ISO8601``, answers
  ``{"entries": [...]}`` (``history(limit, since)``, newest first).
- ``selfcal/R/trigger``: a queryable; the payload is checked by ``agent.requests.parse_trigger``
  and handed to ``on_trigger``, whose ``TriggerReply`` is the answer.
- ``selfcal/R/alive``: a liveliness token while the interface is open.
- ``selfcal/R/drift``: put by ``publish_drift`` when the drift watch confirms a drift.
- ``selfcal/R/watch``: a queryable, ``?limit=N``, answers ``{"windows": [...]}``, the
  judged watch windows newest first (``watch(limit)``).

Malformed requests and failures get ``reply_err`` with a JSON body (``reason``, and for a
trigger ``accepted: false``). Callbacks run on zenoh's threads: the ones given here must
return quickly (hand work to the daemon, never block on it).
"""

from __future__ import annotations

import json
import logging
import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any

import zenoh

from agent.requests import (
    DEFAULT_MAX_SECONDS,
    SCHEMA,
    TriggerRefused,
    TriggerReply,
    TriggerRequest,
    parse_history_parameters,
    parse_trigger,
)
from contract.jsonsafe import json_ready

log = logging.getLogger(__name__)
PREFIX = "selfcal"
_FORBIDDEN = set("/*$?#")


@dataclass(frozen=True)
class Keys:
    """The key expressions of one robot."""

    status: str
    calibration: str
    history: str
    trigger: str
    alive: str
    drift: str = ""
    watch: str = ""


def check_robot_id(robot_id: str) -> str:
    """A robot id usable as one key chunk, or ValueError saying why not."""
    if (
        not isinstance(robot_id, str)
        or not robot_id
        or robot_id.startswith("@")
        or any(c in _FORBIDDEN or c.isspace() or not c.isprintable() for c in robot_id)
    ):
        raise ValueError(
            f"robot id {robot_id!r} cannot be a zenoh key chunk: it must be non-empty, not "
            "start with '@', and hold no '/', '*', '$', '?', '#' or spaces"
        )
    return robot_id


def robot_keys(robot_id: str) -> Keys:
    """Keys for ``robot_id``; a pattern chunk (``*``, ``jarvis-$*``) is allowed for watchers."""
    base = f"{PREFIX}/{robot_id}"
    return Keys(f"{base}/status", f"{base}/calibration", f"{base}/calibration/history",
                f"{base}/trigger", f"{base}/alive", f"{base}/drift", f"{base}/watch")


def now_iso() -> str:
    """The current UTC time as ISO 8601."""
    return datetime.now(UTC).isoformat(timespec="milliseconds")


def encode(body: Mapping[str, Any]) -> bytes:
    """JSON bytes of ``body`` (strict JSON: no NaN)."""
    return json.dumps(json_ready(body), allow_nan=False, separators=(",", ":")).encode()


class FleetInterface:
    """Declares the robot's keys on an open session; the session stays the caller's.

    ``on_trigger(request) -> TriggerReply``; ``current() -> entry | None``;
    ``history(limit, since) -> [entry, ...]`` newest first. ``max_seconds`` bounds a
    calibrate request's window. Use as a context manager or call ``close()``.
    """

    def __init__(
        self,
        session: Any,
        robot_id: str,
        *,
        on_trigger: Callable[[TriggerRequest], TriggerReply],
        current: Callable[[], dict | None],
        history: Callable[[int | None, datetime | None], list[dict]],
        max_seconds: float = DEFAULT_MAX_SECONDS,
        watch: Callable[[int | None], list[dict]] | None = None,
    ) -> None:
        self.robot_id = check_robot_id(robot_id)
        self.keys = robot_keys(robot_id)
        self._on_trigger = on_trigger
        self._current = current
        self._history = history
        self._watch = watch
        self._max_seconds = max_seconds
        self._json = zenoh.Encoding.APPLICATION_JSON
        self._lock = threading.Lock()
        self._status: bytes | None = None
        self._closed = False
        self._entities: list[Any] = []
        declare = session.declare_queryable
        self._status_pub = session.declare_publisher(self.keys.status, encoding=self._json)
        self._calibration_pub = session.declare_publisher(
            self.keys.calibration, encoding=self._json
        )
        self._drift_pub = session.declare_publisher(self.keys.drift, encoding=self._json)
        self._entities += [
            self._drift_pub,
            declare(self.keys.watch, self._answer_watch),
            self._status_pub,
            self._calibration_pub,
            declare(self.keys.status, self._answer_status),
            declare(self.keys.calibration, self._answer_current),
            declare(self.keys.history, self._answer_history),
            declare(self.keys.trigger, self._answer_trigger),
        ]
        # Last, so that a fleet view seeing the robot alive can already query it.
        self._token = session.liveliness().declare_token(self.keys.alive)

    # -- what the daemon calls -------------------------------------------------------
    def publish_status(self, status: Mapping[str, Any]) -> dict[str, Any]:
        """Put a status (on each state change and about every second); return what was sent.

        Expected keys: ``state``, ``since`` (ISO 8601), ``drivers`` ({name: {rate_hz,
        faults, ...}}), ``progress`` ({job, action, phase, fraction, message} or None),
        ``calibration`` (id in force or None), ``log`` (file or None), ``disk_free`` (bytes),
        ``last_error`` (str or None). ``time`` is added when absent.
        """
        if "state" not in status:
            raise ValueError("a status needs a 'state'")
        body = {"time": now_iso(), **status, "schema": SCHEMA, "robot": self.robot_id}
        payload = encode(body)
        with self._lock:
            if self._closed:
                return body
            self._status = payload
            self._status_pub.put(payload)
        return body

    def publish_calibration(self, entry: Mapping[str, Any]) -> dict[str, Any]:
        """Put a history entry when a calibration ends, accepted or rejected.

        Needs ``id`` and ``accepted``; carries ``job`` (the trigger's job id, so ``selfcal
        trigger --wait`` can find its result), ``reasons``, ``parameters`` (SI, radians),
        ``uncertainty``, ``created`` (ISO 8601), ...
        """
        missing = [k for k in ("id", "accepted") if k not in entry]
        if missing:
            raise ValueError(f"a calibration entry needs {', '.join(missing)}")
        body = {**entry, "schema": SCHEMA, "robot": self.robot_id}
        payload = encode(body)
        with self._lock:
            if not self._closed:
                self._calibration_pub.put(payload)
        return body

    def publish_drift(self, drift: Mapping[str, Any]) -> dict[str, Any]:
        """Put a confirmed drift: ``drifted``, ``z``, ``estimate``, ``in_force``, ``since``,
        ``watch`` (window ids), ``mode``, ``applied`` (history id or None)."""
        body = {**drift, "schema": SCHEMA, "robot": self.robot_id}
        payload = encode(body)
        with self._lock:
            if not self._closed:
                self._drift_pub.put(payload)
        return body

    def close(self) -> None:
        """Withdraw the liveliness token, then every queryable and publisher (idempotent)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        self._token.undeclare()
        for entity in reversed(self._entities):
            entity.undeclare()

    def __enter__(self) -> FleetInterface:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- queryables (zenoh threads) --------------------------------------------------
    def _reply(self, query: Any, key: str, body: Mapping[str, Any]) -> None:
        query.reply(key, encode({**body, "schema": SCHEMA, "robot": self.robot_id}),
                    encoding=self._json)

    def _refuse(self, query: Any, body: Mapping[str, Any]) -> None:
        query.reply_err(encode({**body, "schema": SCHEMA, "robot": self.robot_id}),
                        encoding=self._json)

    def _answer_status(self, query: Any) -> None:
        with self._lock:
            latest = self._status
        if latest is None:
            self._refuse(query, {"reason": "no status published yet"})
        else:
            query.reply(self.keys.status, latest, encoding=self._json)

    def _answer_current(self, query: Any) -> None:
        try:
            entry = self._current()
        except Exception as exc:
            log.exception("current calibration")
            self._refuse(query, {"reason": f"internal error: {exc}"})
            return
        if entry is None:
            self._refuse(query, {"reason": "no calibration in force"})
        else:
            self._reply(query, self.keys.calibration, entry)

    def _answer_history(self, query: Any) -> None:
        try:
            limit, since = parse_history_parameters(dict(query.parameters))
        except ValueError as exc:
            self._refuse(query, {"reason": str(exc)})
            return
        try:
            entries = self._history(limit, since)
        except Exception as exc:
            log.exception("calibration history")
            self._refuse(query, {"reason": f"internal error: {exc}"})
            return
        self._reply(query, self.keys.history, {"entries": list(entries)})

    def _answer_watch(self, query: Any) -> None:
        try:
            limit, since = parse_history_parameters(dict(query.parameters))
            if since is not None:
                raise ValueError("unknown parameter 'since' (limit)")
        except ValueError as exc:
            self._refuse(query, {"reason": str(exc)})
            return
        if self._watch is None:
            self._refuse(query, {"reason": "no drift watch on this robot"})
            return
        try:
            windows = self._watch(limit or 20)
        except Exception as exc:
            log.exception("watch windows")
            self._refuse(query, {"reason": f"internal error: {exc}"})
            return
        self._reply(query, self.keys.watch, {"windows": list(windows)})

    def _answer_trigger(self, query: Any) -> None:
        def refuse(reason: str) -> None:
            self._refuse(query, TriggerReply(False, reason).to_dict())

        if str(query.key_expr) != self.keys.trigger:
            refuse(f"a trigger must name one robot: {self.keys.trigger}")
            return
        if any(not k.startswith("_") for k in dict(query.parameters)):
            refuse("a trigger takes no selector parameters: put the request in the payload")
            return
        payload = query.payload.to_bytes() if query.payload is not None else None
        try:
            request = parse_trigger(payload, max_seconds=self._max_seconds)
        except TriggerRefused as exc:
            refuse(exc.reason)
            return
        try:
            reply = self._on_trigger(request)
        except Exception as exc:
            log.exception("trigger %s", request)
            refuse(f"internal error: {exc}")
            return
        self._reply(query, self.keys.trigger, reply.to_dict())
