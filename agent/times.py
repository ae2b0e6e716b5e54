"""UTC instants as the agent writes and reads them: ISO 8601, millisecond, ``Z``."""

from __future__ import annotations

from datetime import UTC, datetime


def utc_now() -> datetime:
    return datetime.now(UTC)


def iso(when: datetime) -> str:
    """ISO 8601 UTC with a Z, to the millisecond."""
    return when.astimezone(UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")


def iso_ns(stamp_ns: int) -> str:
    """:func:`iso` of a time in ns since the epoch."""
    return iso(datetime.fromtimestamp(stamp_ns * 1e-9, tz=UTC))


def parse_iso(text: str) -> datetime:
    """An ISO 8601 instant; naive times are taken as UTC. ValueError when unreadable."""
    when = datetime.fromisoformat(text)
    return when if when.tzinfo else when.replace(tzinfo=UTC)
