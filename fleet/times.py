"""Times in the agent's JSON: ISO-8601 strings read as aware UTC datetimes."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Any


def parse_iso(iso: Any) -> datetime | None:
    """An ISO-8601 string as an aware datetime (naive ones taken as UTC); None when it is
    absent, not a string or not a time (a robot's payload is never trusted)."""
    if not isinstance(iso, str) or not iso:
        return None
    try:
        when = datetime.fromisoformat(iso)
    except ValueError:
        return None
    return when if when.tzinfo else when.replace(tzinfo=UTC)
