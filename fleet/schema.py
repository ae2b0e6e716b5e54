"""The fleet database's tables (SQLAlchemy Core) and their versioned migrations.

Payloads are kept as the agent published them (``body``: its JSON text, verbatim); the
other columns are copies of a few fields for queries. Times are ISO 8601 UTC text.
``MIGRATIONS[n]`` takes a database at version ``n`` to ``n + 1``; ``migrate`` applies those
missing and records the version in ``schema_version``.
"""

from __future__ import annotations

from collections.abc import Callable

from sqlalchemy import (
    Boolean,
    Column,
    Connection,
    Index,
    Integer,
    MetaData,
    Table,
    Text,
    select,
    text,
)

metadata = MetaData()

schema_version = Table("schema_version", metadata, Column("version", Integer, nullable=False))

robots = Table(
    "robots", metadata,
    Column("robot", Text, primary_key=True),
    Column("alive", Boolean, nullable=False, default=False),
    Column("first_seen", Text, nullable=False),
    Column("last_seen", Text, nullable=False),
    Column("alive_changed", Text),
    Column("status", Text),            # the latest status, verbatim
    Column("status_time", Text),
    Column("in_force", Text),          # the status's calibration id
)

status_history = Table(
    "status_history", metadata,
    Column("id", Integer, primary_key=True, autoincrement=True),
    Column("robot", Text, nullable=False),
    Column("time", Text, nullable=False),
    Column("state", Text),
    Column("body", Text, nullable=False),
    Index("ix_status_history_robot_time", "robot", "time"),
)

calibrations = Table(
    "calibrations", metadata,
    Column("robot", Text, primary_key=True),
    Column("id", Text, primary_key=True),
    Column("created", Text),
    Column("accepted", Boolean),
    Column("received", Text, nullable=False),
    Column("body", Text, nullable=False),
    Index("ix_calibrations_robot_created", "robot", "created"),
)

drift = Table(
    "drift", metadata,
    Column("robot", Text, primary_key=True),
    Column("key", Text, primary_key=True),  # since + window ids: one confirmed drift
    Column("since", Text),
    Column("received", Text, nullable=False),
    Column("body", Text, nullable=False),
)

actions = Table(
    "actions", metadata,
    Column("id", Integer, primary_key=True, autoincrement=True),
    Column("time", Text, nullable=False),
    Column("who", Text, nullable=False),
    Column("robot", Text, nullable=False),
    Column("request", Text, nullable=False),
    Column("reply", Text),
)

_V1 = [schema_version, robots, status_history, calibrations, drift, actions]


def _v1(conn: Connection) -> None:
    metadata.create_all(conn, tables=_V1)


MIGRATIONS: list[Callable[[Connection], None]] = [_v1]
VERSION = len(MIGRATIONS)


def current_version(conn: Connection) -> int:
    """The database's schema version (0: empty)."""
    if not conn.dialect.has_table(conn, "schema_version"):
        return 0
    return int(conn.execute(select(schema_version.c.version)).scalar() or 0)


def migrate(conn: Connection) -> int:
    """Apply the missing migrations in this transaction; the version reached.

    A database written by a newer selfcal (a version above ``VERSION``) is refused.
    """
    if conn.dialect.name == "postgresql":  # services starting together migrate one at a time
        conn.execute(text("SELECT pg_advisory_xact_lock(7447001)"))
    version = current_version(conn)
    if version > VERSION:
        raise ValueError(
            f"the fleet database is at schema version {version}, newer than this selfcal's "
            f"{VERSION}: upgrade selfcal"
        )
    for step in MIGRATIONS[version:]:
        step(conn)
    if version == 0:
        conn.execute(schema_version.insert().values(version=VERSION))
    elif version < VERSION:
        conn.execute(schema_version.update().values(version=VERSION))
    return VERSION
