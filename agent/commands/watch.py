"""`selfcal watch [PATTERN]`: a live table of robots from status, calibration and liveliness.

The DRIFT column shows the drift watch: a confirmed drift's parameters (applied or
proposed), else the last window's verdict.

On a terminal the table is redrawn in place (ANSI); otherwise one line per change.
``--once`` prints the table from queries and liveliness and exits.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from datetime import UTC, datetime
from typing import Any

from agent.states import ExitCode, Verdict
from agent.zenoh_args import add_client_arguments

COLUMNS = ("ROBOT", "ALIVE", "STATE", "PROGRESS", "LAST RESULT", "PARAMETERS", "DRIFT", "WHEN")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("watch", help="live table of the robots' state and calibrations")
    p.add_argument("pattern", nargs="?", default="*",
                   help="robot ids to show: an id, '*' (default) or a glob like 'jarvis-*'")
    p.add_argument("--once", action="store_true", help="print the current table and exit")
    p.add_argument("--seconds", type=float, help="stop after this long (default: Ctrl-C)")
    add_client_arguments(p)
    p.set_defaults(func=run)


def chunk_pattern(pattern: str) -> str:
    """A robot-id glob as one zenoh key chunk: ``*`` stays, ``jarvis-*`` -> ``jarvis-$*``."""
    if pattern == "*":
        return pattern
    if "/" in pattern or "**" in pattern or not pattern:
        raise ValueError(f"pattern must match one robot id chunk, got {pattern!r}")
    return pattern.replace("$*", "*").replace("*", "$*")


def format_parameters(params: dict[str, Any], sigma: dict[str, Any] | None = None) -> str:
    """``name=value unit`` (mm, deg, ms) for each parameter, with ``±sigma`` when known."""
    from contract.params import human_unit  # on the run path only: --help stays light

    parts = []
    for name, value in params.items():
        if not isinstance(value, int | float):
            continue
        factor, unit = human_unit(name)
        text = f"{name}={value * factor:.2f}{unit}"
        s = (sigma or {}).get(name)
        if isinstance(s, int | float):
            text += f"±{s * factor:.2f}"
        parts.append(text)
    return " ".join(parts)


def format_drift(status: dict[str, Any], drift: dict[str, Any] | None = None) -> str:
    """The drift watch in a few words: a confirmed drift (which parameters, applied or
    proposed), else the last window's verdict; empty without a watch."""
    watch = status.get("watch") or {}
    confirmed = drift or watch.get("drift")
    if isinstance(confirmed, dict) and confirmed.get("drifted"):
        names = ",".join(str(n) for n in confirmed["drifted"])
        return f"{names} " + ("applied" if confirmed.get("applied") else "proposed")
    last = watch.get("last")
    if isinstance(last, dict) and last.get("verdict"):
        return str(last["verdict"])
    return "off" if watch.get("mode") == "off" else ""


def _age(iso: Any, now: datetime) -> str:
    try:
        when = datetime.fromisoformat(str(iso))
    except ValueError:
        return ""
    when = when if when.tzinfo else when.replace(tzinfo=UTC)
    seconds = max(0.0, (now - when).total_seconds())
    for size, unit in ((86400, "d"), (3600, "h"), (60, "min")):
        if seconds >= size:
            return f"{seconds / size:.0f} {unit} ago"
    return f"{seconds:.0f} s ago"


class Fleet:
    """What is known of each robot, fed from zenoh callbacks (thread-safe)."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.robots: dict[str, dict[str, Any]] = {}
        self.changed = threading.Event()

    def update(self, robot: str, **fields: Any) -> None:
        with self.lock:
            self.robots.setdefault(robot, {"alive": False, "status": None, "result": None})
            self.robots[robot].update(fields)
        self.changed.set()

    def sample(self, kind: str, sample: Any) -> None:
        parts = str(sample.key_expr).split("/")
        if len(parts) < 3:
            return
        robot = parts[1]
        if kind == "alive":
            self.update(robot, alive="DELETE" not in str(sample.kind))
            return
        try:
            body = json.loads(sample.payload.to_bytes())
        except ValueError:
            return
        if kind == "history" and isinstance(body, dict):
            entries = body.get("entries") or [None]
            if isinstance(entries[0], dict):
                self.update(robot, result=entries[0])
        elif isinstance(body, dict):
            self.update(robot, **{kind: body})

    def rows(self, now: datetime) -> list[tuple[str, ...]]:
        with self.lock:
            robots = {k: dict(v) for k, v in self.robots.items()}
        rows: list[tuple[str, ...]] = []
        for robot in sorted(robots):
            info = robots[robot]
            status, result = info["status"] or {}, info["result"] or {}
            progress = status.get("progress") or {}
            share = progress.get("fraction")
            prog = (f"{progress.get('phase', '')}"
                    + (f" {share:.0%}" if isinstance(share, int | float) else "")).strip()
            verdict = ""
            if result:
                word = Verdict.of(result)
                verdict = f"{result.get('id')} {word}"
                if result.get("reasons") and not result.get("accepted"):
                    verdict += f": {result['reasons'][0]}"
            rows.append((robot, "yes" if info["alive"] else "no", str(status.get("state", "?")),
                         prog, verdict, format_parameters(result.get("parameters") or {}),
                         format_drift(status, info.get("drift")),
                         _age(result.get("created"), now) if result else ""))
        return rows


def render(rows: list[tuple[str, ...]], width: int | None = None) -> str:
    """The table as aligned text, each line cut to ``width``."""
    table = [COLUMNS, *rows]
    widths = [max(len(r[i]) for r in table) for i in range(len(COLUMNS))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip()
             for r in table]
    if not rows:
        lines.append("(no robot seen)")
    return "\n".join(line[:width] if width else line for line in lines)


def _prime(session: Any, fleet: Fleet, keys: Any, timeout: float) -> None:
    """Fill the fleet from liveliness, the status queryable and the last history entry."""
    for reply in session.liveliness().get(keys.alive, timeout=timeout):
        if reply.ok is not None:
            fleet.sample("alive", reply.ok)
    for kind, key in (("status", keys.status), ("history", f"{keys.history}?limit=1")):
        for reply in session.get(key, timeout=timeout):
            if reply.ok is not None:
                fleet.sample(kind, reply.ok)


def run(args: argparse.Namespace) -> int:
    import shutil

    import zenoh

    from agent.api import robot_keys
    from agent.zenoh_config import client_config_from_args

    try:
        keys = robot_keys(chunk_pattern(args.pattern))
        zenoh.KeyExpr(keys.status)
        config = client_config_from_args(args)
    except (ValueError, zenoh.ZError) as exc:
        print(f"selfcal: bad input: {exc}", file=sys.stderr)
        return ExitCode.BAD_INPUT
    try:
        session = zenoh.open(config)
    except zenoh.ZError as exc:
        print(f"no answer: nothing reachable ({str(exc).split(' at /')[0]})", file=sys.stderr)
        return ExitCode.NO_ANSWER
    fleet, subs = Fleet(), []
    try:
        if args.once:
            _prime(session, fleet, keys, args.timeout)
            print(render(fleet.rows(datetime.now(UTC))))
            return ExitCode.OK
        subs = [session.liveliness().declare_subscriber(
                    keys.alive, lambda s: fleet.sample("alive", s), history=True),
                session.declare_subscriber(keys.status, lambda s: fleet.sample("status", s)),
                session.declare_subscriber(keys.calibration,
                                           lambda s: fleet.sample("result", s)),
                session.declare_subscriber(keys.drift, lambda s: fleet.sample("drift", s))]
        _prime(session, fleet, keys, args.timeout)
        tty = sys.stdout.isatty()
        end = time.monotonic() + args.seconds if args.seconds else float("inf")
        shown: dict[str, tuple[str, ...]] = {}
        while time.monotonic() < end:
            fleet.changed.wait(min(1.0, max(0.0, end - time.monotonic())))
            fleet.changed.clear()
            rows = fleet.rows(datetime.now(UTC))
            if tty:  # home, clear, table: ages refresh every second
                width = shutil.get_terminal_size().columns
                sys.stdout.write("\x1b[H\x1b[J" + render(rows, width) + "\n")
                sys.stdout.flush()
                continue
            for row in rows:
                if shown.get(row[0], ())[:-1] != row[:-1]:
                    shown[row[0]] = row
                    stamp = datetime.now(UTC).strftime("%H:%M:%S")
                    print(stamp, "  ".join(f"{c.lower()}={v}" for c, v in zip(
                        COLUMNS, row, strict=True) if v), flush=True)
        return ExitCode.OK
    finally:
        for s in subs:
            s.undeclare()
        session.close()
