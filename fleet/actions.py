"""Technicians' actions: the token file, and a request sent as the agent's trigger query.

The token file holds one ``NAME TOKEN`` a line (``#`` comments, blank lines allowed); a
request carrying ``Authorization: Bearer TOKEN`` acts as NAME. Without a token file the
service is read-only.
"""

from __future__ import annotations

import hmac
import json
from pathlib import Path
from typing import Any

from contract.jsonsafe import finite_number
from fleet import jsontext

ACTIONS = ("calibrate", "arm", "cancel", "apply")
MIN_TOKEN = 16


def load_tokens(path: Path) -> dict[str, str]:
    """``{token: name}`` from a token file, or ValueError naming the bad line."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ValueError(f"--token-file {path}: {exc.strerror or exc}") from None
    tokens: dict[str, str] = {}
    for number, line in enumerate(text.splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        parts = line.split()
        if len(parts) != 2:
            raise ValueError(f"--token-file {path} line {number}: expected 'NAME TOKEN'")
        name, token = parts
        if len(token) < MIN_TOKEN:
            raise ValueError(
                f"--token-file {path} line {number}: the token of {name!r} is shorter than "
                f"{MIN_TOKEN} characters"
            )
        if token in tokens:
            raise ValueError(f"--token-file {path} line {number}: token repeated")
        tokens[token] = name
    if not tokens:
        raise ValueError(f"--token-file {path}: no 'NAME TOKEN' line")
    return tokens


def who(tokens: dict[str, str] | None, authorization: str | None) -> str | None:
    """The technician a bearer header names, or None (constant-time comparison)."""
    if not tokens or not authorization or not authorization.startswith("Bearer "):
        return None
    given = authorization[len("Bearer "):].strip().encode()
    found = None
    for token, name in tokens.items():
        if hmac.compare_digest(token.encode(), given):
            found = name
    return found


def trigger_request(body: Any) -> dict[str, Any]:
    """The agent's trigger payload for a dashboard request, or ValueError saying why not."""
    if not isinstance(body, dict):
        raise ValueError("the request must be a JSON object with an 'action'")
    action = body.get("action")
    if action not in ACTIONS:
        raise ValueError(f"action must be one of {', '.join(ACTIONS)}, got {action!r}")
    request: dict[str, Any] = {"schema": 1, "action": action}
    if action == "calibrate":
        seconds = body.get("seconds")
        if not finite_number(seconds) or seconds <= 0:
            raise ValueError("calibrate needs 'seconds', a positive number")
        request["seconds"] = float(seconds)
    if action == "apply":
        if not isinstance(body.get("id"), str) or not body["id"]:
            raise ValueError("apply needs 'id', the calibration (or watch window) id")
        request["id"] = body["id"]
    return request


def send_trigger(session: Any, robot: str, request: dict[str, Any],
                 timeout: float) -> dict[str, Any] | None:
    """The robot's reply to a trigger query, or None when nothing answered."""
    key = f"selfcal/{robot}/trigger"
    for reply in session.get(key, payload=json.dumps(request).encode(), timeout=timeout):
        sample = reply.ok if reply.ok is not None else reply.err
        try:
            body, _ = jsontext.loads(sample.payload.to_bytes(), nan_as_null=True)
        except jsontext.NotJson:
            continue
        if isinstance(body, dict) and ("accepted" in body or "reason" in body):
            return {"accepted": bool(body.get("accepted")), **body}
    return None
