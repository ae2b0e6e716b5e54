"""The host's checks: the state and log directories writable with room for the disk budget,
the Zenoh session opening, and both sources on one host clock within the time-offset box."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

import zenoh

from agent.doctor.check import Check, fail, ok, warn
from agent.zenoh_config import session_config

if TYPE_CHECKING:
    from contract.robotfile import RobotFile


def _existing(path: Path) -> Path:
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def check_directory(name: str, path: Path, budget_mb: float | None) -> Check:
    """``path`` (or the folder it will be made in) writable; free space against the budget."""
    base = _existing(path)
    if not base.is_dir():
        return fail(name, f"{path}: {base} is not a directory",
                    f"set [agent] {name} to a directory")
    try:
        with tempfile.NamedTemporaryFile(dir=base, prefix=".selfcal-doctor-"):
            pass
    except OSError as exc:
        return fail(name, f"{path}: cannot write in {base} ({exc.strerror or exc})",
                    f"make {base} writable for the agent's user (systemd: StateDirectory=), "
                    f"or set [agent] {name}")
    made = "" if base == path else f" (to be created in {base})"
    free_mb = shutil.disk_usage(base).free / 1e6
    if budget_mb is not None and free_mb < budget_mb:
        return warn(name, f"{path}{made} writable, {free_mb:.0f} MB free: less than the "
                    f"disk budget of {budget_mb:.0f} MB",
                    "free disk space or lower [agent] disk_budget_mb", free_mb=free_mb)
    extra = f", disk budget {budget_mb:.0f} MB" if budget_mb is not None else ""
    return ok(name, f"{path}{made} writable, {free_mb:.0f} MB free{extra}", free_mb=free_mb)


def check_state(spec: RobotFile) -> list[Check]:
    a = spec.agent
    out = [check_directory("state_dir", a.state_dir, a.disk_budget_mb)]
    if a.log_dir != a.state_dir / "logs":
        out.append(check_directory("log_dir", a.log_dir, a.disk_budget_mb))
    return out


def check_zenoh(spec: RobotFile) -> Check:
    """Open (and close) the session the agent would open."""
    try:
        table = dict(spec.sections.get("zenoh", {}))
        if spec.zenoh.config is not None:
            table["config"] = str(spec.zenoh.config)
        config = session_config(table)
    except ValueError as exc:
        return fail("zenoh", f"bad configuration: {exc}", "fix [zenoh] or ZENOH_CONFIG")
    where = ", ".join(spec.zenoh.listen) if spec.zenoh.config is None else str(spec.zenoh.config)
    if os.environ.get("ZENOH_CONFIG") and not spec.sections.get("zenoh"):
        where = f"ZENOH_CONFIG={os.environ['ZENOH_CONFIG']}"
    try:
        session = zenoh.open(config)
    except Exception as exc:  # noqa: BLE001 - zenoh raises its own ZError
        return fail("zenoh", f"the session does not open ({where}): {exc}",
                    "an endpoint in use (an agent already running?) or not this host's: fix "
                    "[zenoh] listen/connect")
    session.close()
    return ok("zenoh", f"session opens ({where})")


def check_clocks(spec: RobotFile, nav_latency: float | None, can_lag: float | None) -> Check:
    """Both sources stamped on the host clock, their disagreement within the offset box."""
    box = spec.bounds.get("time_offset", 0.0)
    parts = []
    if can_lag is not None:
        parts.append(f"CAN frames stamped {can_lag * 1e3:+.1f} ms from their arrival")
    if nav_latency is not None:
        parts.append(f"NAV350 answers {nav_latency * 1e3:.1f} ms late")
    text = "; ".join(parts)
    if can_lag is not None and abs(can_lag) > max(box, 0.05):
        return fail("clocks", f"{text}: the CAN stamps are not on this host's clock",
                    "run socketcand (or the CAN interface) on this host, or sync the clocks "
                    "(chrony)", can_lag_s=can_lag)
    worst = max(abs(can_lag or 0.0), nav_latency or 0.0)
    if worst > box:
        return warn("clocks", f"{text}: more than the time_offset box of "
                    f"+-{box * 1e3:.0f} ms", "widen [bounds] time_offset (0.1 s for a NAV350)",
                    box_s=box)
    return ok("clocks", f"{text}; within the time_offset box of +-{box * 1e3:.0f} ms",
              box_s=box)
