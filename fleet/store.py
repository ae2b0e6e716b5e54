"""The fleet's record on SQLAlchemy Core: SQLite by default (WAL), PostgreSQL by URL.

One writer (the ingest's thread) hands ``write`` batches of events; readers (the web app)
call the query methods from any thread. Status is kept as the latest per robot plus a
history downsampled to one sample per ``status_every_s`` (and every state change), pruned
after ``retention_days``; calibrations and drift events are kept, deduplicated by id.
"""

from __future__ import annotations

import json
import logging
import threading
from collections.abc import Iterable
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

from sqlalchemy import (
    Engine,
    bindparam,
    create_engine,
    delete,
    event,
    func,
    insert,
    select,
    update,
)
from sqlalchemy.dialects import postgresql, sqlite

from fleet import schema as t
from fleet.times import parse_iso

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Event:
    """One thing heard: ``kind`` is status | calibration | drift | alive."""

    kind: str
    robot: str
    time: str                 # ISO 8601 UTC: the payload's time, else when it was heard
    body: str | None = None   # the payload's JSON text, verbatim
    fields: dict[str, Any] | None = None  # a few decoded fields (id, accepted, state, ...)
    alive: bool | None = None


def now_iso() -> str:
    return datetime.now(UTC).isoformat(timespec="milliseconds")


def database_url(text: str) -> str:
    """A SQLAlchemy URL from ``--db``: a path (SQLite) or ``sqlite:``/``postgresql:`` URL."""
    if text.startswith(("postgresql://", "postgres://")):
        return "postgresql+psycopg://" + text.split("://", 1)[1]
    if text.startswith(("postgresql+psycopg://", "sqlite://")):
        return text
    if "://" in text:
        raise ValueError(
            f"--db must be a file path, sqlite:///PATH or postgresql://..., got {text!r}"
        )
    path = Path(text).expanduser()
    if path.is_dir():
        raise ValueError(f"--db {text} is a directory: give a file, e.g. {path / 'fleet.sqlite'}")
    if not path.parent.is_dir():
        raise ValueError(f"--db {text}: directory {path.parent} does not exist")
    return f"sqlite:///{path.resolve()}"


def _sqlite_pragmas(dbapi_connection: Any, _record: Any) -> None:
    cursor = dbapi_connection.cursor()
    cursor.execute("PRAGMA journal_mode=WAL")
    cursor.execute("PRAGMA synchronous=NORMAL")
    cursor.execute("PRAGMA busy_timeout=5000")
    cursor.close()


_SET_STATUS = update(t.robots).where(t.robots.c.robot == bindparam("key")).values(
    status=bindparam("status"), status_time=bindparam("status_time"),
    last_seen=bindparam("last_seen"), in_force=bindparam("in_force"))
_SET_ALIVE = update(t.robots).where(t.robots.c.robot == bindparam("key")).values(
    alive=bindparam("alive"), alive_changed=bindparam("alive_changed"),
    last_seen=bindparam("last_seen"))


class Store:
    """The database behind the service (see module doc)."""

    def __init__(self, url: str, *, status_every_s: float = 60.0,
                 retention_days: float = 30.0) -> None:
        self.url = database_url(url)
        self.status_every_s = status_every_s
        self.retention_days = retention_days
        self.engine: Engine = create_engine(self.url, future=True)
        if self.engine.dialect.name == "sqlite":
            event.listen(self.engine, "connect", _sqlite_pragmas)
        with self.engine.begin() as conn:
            self.version = t.migrate(conn)
        self._lock = threading.Lock()
        self._kept: dict[str, tuple[datetime, str | None]] = {}  # robot: last history sample
        with self.engine.connect() as conn:
            rows = conn.execute(select(t.status_history.c.robot,
                                       func.max(t.status_history.c.time))
                                .group_by(t.status_history.c.robot))
            for robot, when in rows:
                parsed = parse_iso(when)
                if parsed is not None:
                    self._kept[robot] = (parsed, None)

    def close(self) -> None:
        self.engine.dispose()

    # -- writing ------------------------------------------------------------------------
    def _ignoring_duplicates(self, table: Any) -> Any:
        """An INSERT that skips rows whose primary key is there (another service wrote it)."""
        if self.engine.dialect.name == "sqlite":
            return sqlite.insert(table).on_conflict_do_nothing()
        return postgresql.insert(table).on_conflict_do_nothing()

    def _insert_new(self, table: Any, rows: list[dict[str, Any]]) -> None:
        if rows:
            with self.engine.begin() as conn:
                conn.execute(self._ignoring_duplicates(table), rows)

    def _new(self, table: Any, column: str,
             rows: dict[tuple[str, str], dict[str, Any]]) -> list[dict[str, Any]]:
        """The rows of ``rows`` ((robot, key): row) not in ``table`` yet."""
        by_robot: dict[str, set[str]] = {}
        for robot, key in rows:
            by_robot.setdefault(robot, set()).add(key)
        out: list[dict[str, Any]] = []
        with self.engine.connect() as conn:
            for robot, keys in by_robot.items():
                col = table.c[column]
                have = set(conn.execute(select(col).where(
                    table.c.robot == robot, col.in_(keys))).scalars())
                out += [rows[(robot, k)] for k in sorted(keys - have)]
        return out

    def write(self, events: list[Event]) -> dict[str, int]:
        """Store a batch: robots and statuses in one transaction, then the new entries (a
        crash in between loses none: the next start backfills them). Counts of new
        calibrations and drift events."""
        received = now_iso()
        latest: dict[str, Event] = {}
        history: list[dict[str, Any]] = []
        cals: dict[tuple[str, str], dict[str, Any]] = {}
        drifts: dict[tuple[str, str], dict[str, Any]] = {}
        alive: dict[str, Event] = {}
        seen: dict[str, str] = {}
        with self._lock:  # what is kept is decided here, remembered once it is committed
            kept = dict(self._kept)
        for ev in events:
            seen[ev.robot] = max(seen.get(ev.robot, ev.time), ev.time)
            f = ev.fields or {}
            if ev.kind == "status":
                if ev.robot not in latest or ev.time >= latest[ev.robot].time:
                    latest[ev.robot] = ev
                if _keep(kept, ev.robot, ev.time, f.get("state"), self.status_every_s):
                    history.append({"robot": ev.robot, "time": ev.time,
                                    "state": f.get("state"), "body": ev.body})
            elif ev.kind == "calibration":
                cals[(ev.robot, f["id"])] = {
                    "robot": ev.robot, "id": f["id"], "created": f.get("created"),
                    "accepted": bool(f.get("accepted")), "received": received, "body": ev.body}
            elif ev.kind == "drift":
                drifts[(ev.robot, f["key"])] = {
                    "robot": ev.robot, "key": f["key"], "since": f.get("since"),
                    "received": received, "body": ev.body}
            elif ev.kind == "alive":
                alive[ev.robot] = ev
        new_cals = self._new(t.calibrations, "id", cals)
        new_drift = self._new(t.drift, "key", drifts)
        with self.engine.begin() as conn:
            known = set(conn.execute(select(t.robots.c.robot).where(
                t.robots.c.robot.in_(list(seen)))).scalars()) if seen else set()
            if seen.keys() - known:
                conn.execute(self._ignoring_duplicates(t.robots), [
                    {"robot": robot, "alive": False, "first_seen": received,
                     "last_seen": received} for robot in sorted(seen.keys() - known)])
            if latest:
                conn.execute(_SET_STATUS, [
                    {"key": robot, "status": ev.body, "status_time": ev.time,
                     "last_seen": received, "in_force": (ev.fields or {}).get("calibration")}
                    for robot, ev in latest.items()])
            if alive:
                conn.execute(_SET_ALIVE, [
                    {"key": robot, "alive": bool(ev.alive), "alive_changed": ev.time,
                     "last_seen": received} for robot, ev in alive.items()])
            if history:
                conn.execute(insert(t.status_history), history)
        with self._lock:
            self._kept.update({row["robot"]: kept[row["robot"]] for row in history})
        self._insert_new(t.calibrations, new_cals)
        self._insert_new(t.drift, new_drift)
        return {"calibrations": len(new_cals), "drift": len(new_drift)}

    def prune(self, now: datetime | None = None) -> int:
        """Delete status history older than the retention; rows deleted."""
        cutoff = ((now or datetime.now(UTC)) - timedelta(days=self.retention_days)).isoformat()
        with self.engine.begin() as conn:
            result = conn.execute(delete(t.status_history).where(
                t.status_history.c.time < cutoff))
        return max(0, result.rowcount or 0)

    def log_action(self, who: str, robot: str, request: dict[str, Any],
                   reply: dict[str, Any] | None) -> None:
        with self.engine.begin() as conn:
            conn.execute(insert(t.actions).values(
                time=now_iso(), who=who, robot=robot, request=json.dumps(request),
                reply=None if reply is None else json.dumps(reply)))

    # -- reading ------------------------------------------------------------------------
    def robots(self) -> list[dict[str, Any]]:
        """Every robot: alive, last_seen, status (verbatim JSON, decoded)."""
        with self.engine.connect() as conn:
            rows = conn.execute(select(t.robots).order_by(t.robots.c.robot)).mappings().all()
        return [_robot_row(r) for r in rows]

    def robot(self, robot: str) -> dict[str, Any] | None:
        with self.engine.connect() as conn:
            row = conn.execute(select(t.robots).where(t.robots.c.robot == robot)).mappings()
            first = row.first()
        return None if first is None else _robot_row(first)

    def calibrations(self, robot: str | None = None, limit: int | None = None,
                     newest_first: bool = True) -> list[dict[str, Any]]:
        """Calibration entries as published (decoded), by ``created``."""
        c = t.calibrations.c
        q = select(c.body)
        if robot is not None:
            q = q.where(c.robot == robot)
        q = q.order_by(c.created.desc() if newest_first else c.created, c.received)
        if limit is not None:
            q = q.limit(limit)
        with self.engine.connect() as conn:
            return _bodies(conn.execute(q).scalars())

    def last_calibrations(self) -> dict[str, dict[str, Any]]:
        """Each robot's newest calibration entry (by ``created``)."""
        c = t.calibrations.c
        newest = (select(c.robot, func.max(c.created).label("created"))
                  .group_by(c.robot).subquery())
        q = select(c.robot, c.body).join(
            newest, (c.robot == newest.c.robot) & (c.created == newest.c.created))
        with self.engine.connect() as conn:
            return _bodies_by_robot(conn.execute(q))

    def newest_created(self, robot: str) -> str | None:
        """When the robot's newest stored calibration was made (its ``created``), if any."""
        c = t.calibrations.c
        with self.engine.connect() as conn:
            return conn.execute(select(func.max(c.created)).where(c.robot == robot)).scalar()

    def in_force(self) -> dict[str, dict[str, Any]]:
        """Each robot's calibration in force (the id its status names), when stored."""
        c, r = t.calibrations.c, t.robots.c
        q = select(c.robot, c.body).join(t.robots, (c.robot == r.robot) & (c.id == r.in_force))
        with self.engine.connect() as conn:
            return _bodies_by_robot(conn.execute(q))

    def last_drifts(self) -> dict[str, dict[str, Any]]:
        """Each robot's newest drift event."""
        c = t.drift.c
        newest = (select(c.robot, func.max(c.received).label("received"))
                  .group_by(c.robot).subquery())
        q = select(c.robot, c.body).join(
            newest, (c.robot == newest.c.robot) & (c.received == newest.c.received))
        with self.engine.connect() as conn:
            return _bodies_by_robot(conn.execute(q))

    def calibration(self, robot: str, cal_id: str) -> dict[str, Any] | None:
        c = t.calibrations.c
        with self.engine.connect() as conn:
            body = conn.execute(select(c.body).where(c.robot == robot, c.id == cal_id)).scalar()
        return None if body is None else _body(body)

    def drifts(self, robot: str | None = None, limit: int | None = None) -> list[dict[str, Any]]:
        """Drift events as published (decoded), newest first."""
        c = t.drift.c
        q = select(c.body).order_by(c.received.desc())
        if robot is not None:
            q = q.where(c.robot == robot)
        if limit is not None:
            q = q.limit(limit)
        with self.engine.connect() as conn:
            return _bodies(conn.execute(q).scalars())

    def status_history(self, robot: str, limit: int = 2000) -> list[dict[str, Any]]:
        """The downsampled status history, oldest first (the last ``limit``)."""
        c = t.status_history.c
        q = select(c.body).where(c.robot == robot).order_by(c.time.desc()).limit(limit)
        with self.engine.connect() as conn:
            return _bodies(reversed(conn.execute(q).scalars().all()))

    def actions(self, limit: int = 100) -> list[dict[str, Any]]:
        c = t.actions.c
        q = select(t.actions).order_by(c.id.desc()).limit(limit)
        with self.engine.connect() as conn:
            rows = conn.execute(q).mappings().all()
        return [{"time": r["time"], "who": r["who"], "robot": r["robot"],
                 "request": _body(r["request"]),
                 "reply": None if r["reply"] is None else _body(r["reply"])} for r in rows]

    def counts(self) -> dict[str, int]:
        """Rows per table (for the stats endpoint and the benchmark)."""
        out = {}
        with self.engine.connect() as conn:
            for table in (t.robots, t.status_history, t.calibrations, t.drift, t.actions):
                out[table.name] = int(conn.execute(select(func.count()).select_from(table))
                                      .scalar() or 0)
        return out


def _robot_row(r: Any) -> dict[str, Any]:
    return {"robot": r["robot"], "alive": bool(r["alive"]), "first_seen": r["first_seen"],
            "last_seen": r["last_seen"], "alive_changed": r["alive_changed"],
            "status": None if r["status"] is None else _body(r["status"])}


def _keep(kept: dict[str, tuple[datetime, str | None]], robot: str, when_iso: str,
          state: Any, every_s: float) -> bool:
    """Whether this status goes into the downsampled history (``kept``: each robot's last
    kept status, updated when it is)."""
    when = parse_iso(when_iso)
    if when is None:
        return False
    last = kept.get(robot)
    keep = last is None or state != last[1] or (when - last[0]).total_seconds() >= every_s
    if keep:
        kept[robot] = (when, state if isinstance(state, str) else None)
    return keep


def _body(text: str) -> Any:
    """A stored JSON text, decoded; None (logged) for one a service before strict reading
    stored and no longer decodes (a BOM, NUL characters), so one row cannot take a page down."""
    try:
        return json.loads(text)
    except (ValueError, RecursionError) as exc:
        log.warning("a stored row is not readable JSON (%s); skipped", exc)
        return None


def _bodies(texts: Iterable[str]) -> list[Any]:
    return [b for b in map(_body, texts) if b is not None]


def _bodies_by_robot(rows: Iterable[Any]) -> dict[str, Any]:
    return {robot: b for robot, text in rows if (b := _body(text)) is not None}
