"""What the dashboard and the JSON API show: each robot's summary and its alerts.

Payloads stay as the agent published them; a summary only puts them side by side. Alerts:
``offline`` (no liveliness token), ``rejected`` (the newest result was rejected), ``drift``
(a confirmed drift not applied and not followed by an accepted calibration), ``stale`` (the
calibration in force is older than ``stale_days``, or none is known).
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from typing import Any

from fleet.store import Store
from fleet.times import parse_iso

ALERT_KINDS = ("offline", "rejected", "drift", "stale")


@dataclass(frozen=True)
class Settings:
    stale_days: float = 180.0


def _newest_drift(robot: dict[str, Any]) -> dict[str, Any] | None:
    """The newest confirmed drift known: the last drift event stored, or the one the status's
    ``watch`` object carries when newer (a drift put while the service was down)."""
    event = robot.get("drift")
    watch = ((robot.get("status") or {}).get("watch") or {})
    current = watch.get("drift") if isinstance(watch, dict) else None
    if not isinstance(current, dict) or not isinstance(current.get("drifted"), list):
        return event
    if event is None or (parse_iso(current.get("since")) or datetime.min.replace(tzinfo=UTC)) > (
            parse_iso(event.get("since")) or datetime.min.replace(tzinfo=UTC)):
        return current
    return event


def alerts_of(robot: dict[str, Any], settings: Settings, now: datetime) -> list[dict[str, Any]]:
    """The alerts of one summary (see module doc)."""
    rid, out = robot["robot"], []

    def alert(kind: str, message: str, since: Any) -> None:
        out.append({"robot": rid, "kind": kind, "message": message, "since": since})

    if not robot["alive"]:
        alert("offline", "no liveliness token: the agent is not running or unreachable",
              robot.get("alive_changed") or robot.get("last_seen"))
    last = robot.get("last_result")
    if last is not None and last.get("accepted") is False:
        reasons = "; ".join(map(str, last.get("reasons") or [])) or "no reason given"
        alert("rejected", f"{last.get('id')} rejected: {reasons}", last.get("created"))
    drift = _newest_drift(robot)
    if drift is not None and not drift.get("applied"):
        since = parse_iso(drift.get("since"))
        later = last is not None and last.get("accepted") and since is not None and (
            (parse_iso(last.get("created")) or since) > since)
        if not later:
            names = ", ".join(map(str, drift.get("drifted") or [])) or "?"
            alert("drift", f"drift confirmed: {names}", drift.get("since"))
    in_force = robot.get("in_force") or {}
    created = parse_iso(in_force.get("created"))
    if created is None:
        alert("stale", "no calibration in force is known", None)
    elif now - created > timedelta(days=settings.stale_days):
        days = (now - created).total_seconds() / 86400
        alert("stale", f"calibration {in_force.get('id')} is {days:.0f} days old "
              f"(limit {settings.stale_days:g} days)", in_force.get("created"))
    return out


def summaries(store: Store, settings: Settings, now: datetime | None = None) -> list[dict]:
    """Every robot's summary: its row, calibration in force, newest result, drift, alerts."""
    now = now or datetime.now(UTC)
    last, in_force, drifts = store.last_calibrations(), store.in_force(), store.last_drifts()
    out = []
    for row in store.robots():
        rid = row["robot"]
        robot = {**row, "in_force": in_force.get(rid), "last_result": last.get(rid),
                 "drift": drifts.get(rid)}
        robot["alerts"] = alerts_of(robot, settings, now)
        out.append(robot)
    return out


def summary(store: Store, robot_id: str, settings: Settings, now: datetime | None = None,
            history: int = 500) -> dict[str, Any] | None:
    """One robot's summary plus its drift events and the last ``history`` statuses kept."""
    row = store.robot(robot_id)
    if row is None:
        return None
    now = now or datetime.now(UTC)
    entries = store.calibrations(robot_id, limit=1)
    status = row.get("status") or {}
    cal_id = status.get("calibration")
    in_force = store.calibration(robot_id, cal_id) if isinstance(cal_id, str) else None
    drifts = store.drifts(robot_id)
    robot = {**row, "in_force": in_force, "last_result": entries[0] if entries else None,
             "drift": drifts[0] if drifts else None}
    robot["alerts"] = alerts_of(robot, settings, now)
    robot["drifts"] = drifts
    robot["status_history"] = store.status_history(robot_id, history) if history else []
    return robot


CSV_FIELDS = ("id", "created", "accepted", "trigger", "job", "reasons")


def calibrations_csv(entries: list[dict[str, Any]]) -> str:
    """A CSV of calibration entries: a few fields, then each parameter and its sigma (SI)."""
    names: list[str] = []
    for entry in entries:
        for name in entry.get("parameters") or {}:
            if name not in names:
                names.append(name)
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow([*CSV_FIELDS, *names, *(f"{n}_sigma" for n in names)])
    for e in entries:
        params, sigma = e.get("parameters") or {}, e.get("uncertainty") or {}
        writer.writerow([e.get("id"), e.get("created"), e.get("accepted"), e.get("trigger"),
                         e.get("job"), "; ".join(map(str, e.get("reasons") or [])),
                         *(params.get(n) for n in names), *(sigma.get(n) for n in names)])
    return out.getvalue()
