"""Queries the web side makes to a robot when a page asks: its recent drift-watch windows.

Nothing here is stored: the robot answers from its own store (``selfcal/R/watch?limit=N``,
``{"windows": [...]}`` newest first, each window as the agent keeps it).
"""

from __future__ import annotations

from typing import Any

from fleet import jsontext

MAX_WINDOWS = 200


def watch_windows(session: Any, robot: str, limit: int, timeout: float) -> dict[str, Any] | None:
    """``{"windows": [...]}`` from the robot, ``{"windows": [], "reason": ...}`` when it
    refuses (no drift watch there), or None when nothing answered."""
    selector = f"selfcal/{robot}/watch?limit={max(1, min(limit, MAX_WINDOWS))}"
    for reply in session.get(selector, timeout=timeout):
        ok = reply.ok is not None
        sample = reply.ok if ok else reply.err
        try:
            body, _ = jsontext.loads(sample.payload.to_bytes(), nan_as_null=True)
        except jsontext.NotJson:
            continue
        if not isinstance(body, dict):
            continue
        if ok and isinstance(body.get("windows"), list):
            return {"windows": [w for w in body["windows"] if isinstance(w, dict)]}
        if not ok:
            return {"windows": [], "reason": str(body.get("reason") or "refused")}
    return None
