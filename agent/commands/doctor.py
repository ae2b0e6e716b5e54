"""`selfcal doctor --robot ROBOT.toml [--seconds N] [--json]`: what the agent will need.

Each check is a line ``ok`` / ``warn`` / ``FAIL`` with a reason and, unless ok, a fix: the
robot file; the NAV350 (reachable, login, navigation mode, scan rate and beams, clock
settled and its drift, answer latency); the CAN bus (frames, each configured message
decoded at its rate, the wheels counting, the steering in range, error frames); both
sources on one host clock within the time-offset box; the state directory writable with
its disk budget; the Zenoh session opening. The NAV350 and the CAN bus are listened to
together for ``--seconds``. Exit 0 all ok, 1 a warning, 3 a failure, 2 bad input.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
from pathlib import Path
from types import SimpleNamespace
from typing import Any

from agent.argtypes import number

EXIT_BAD_INPUT = 2


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("doctor", help="check the robot file, sensors, clocks, disk and Zenoh")
    p.add_argument("--robot", type=Path, required=True, help="robot file (TOML)")
    p.add_argument(
        "--seconds", type=number(float, 0.5, 600.0), default=5.0,
        help="how long to listen to the NAV350 and the CAN bus (0.5..600 s)",
    )
    p.add_argument("--json", action="store_true", help="print the checks as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from agent.doctor.check import fail, ok, warn
    from agent.robotfile import RobotFileError, load_robot

    if not args.robot.exists():
        print(f"selfcal: bad input: {args.robot}: no such robot file", file=sys.stderr)
        return EXIT_BAD_INPUT
    checks = []
    say = (lambda c: None) if args.json else (lambda c: print(c.line(), flush=True))
    try:
        spec = load_robot(args.robot)
    except RobotFileError as exc:
        c = fail("robot file", str(exc), "fix the keys named (README: The robot file)")
        say(c)
        return _finish(args, [c])
    c = ok("robot file", f"{args.robot}: model {spec.model}, robot {spec.robot_id}")
    if spec.warnings:
        c = warn("robot file", "; ".join(spec.warnings), "check the values named")
    checks.append(c)
    say(c)
    if spec.nav350 is None and spec.can is None:
        c = fail("drivers", "the robot file configures neither [nav350] nor [can]",
                 "add them (selfcal init writes both, commented)")
        checks.append(c)
        say(c)
    facts = _sensors(spec, args.seconds)
    for key in ("nav350", "can"):
        for c in facts[key].checks if facts.get(key) else []:
            checks.append(c)
            say(c)
    if spec.nav350 is not None and spec.can is not None:
        from agent.doctor.host import check_clocks

        nav, can = facts["nav350"], facts["can"]
        if nav.latency_s is not None and can.stamp_lag_s is not None:
            c = check_clocks(spec, nav.latency_s, can.stamp_lag_s)
            checks.append(c)
            say(c)
    from agent.doctor.host import check_state, check_zenoh

    for c in [*check_state(spec), check_zenoh(spec)]:
        checks.append(c)
        say(c)
    return _finish(args, checks)


def _sensors(spec: Any, seconds: float) -> dict[str, Any]:
    """The NAV350 and CAN checks, run side by side."""
    from agent.doctor.can import check_can
    from agent.doctor.nav350 import check_nav350

    facts: dict[str, Any] = {}
    jobs: list[tuple[str, Any]] = []
    if spec.nav350 is not None:
        jobs.append(("nav350", check_nav350))
    if spec.can is not None:
        jobs.append(("can", check_can))

    def work(key: str, fn: Any) -> None:
        try:
            facts[key] = fn(spec, seconds)
        except Exception as exc:  # noqa: BLE001 - one line for the user, as the CLI does
            from agent.doctor.check import fail

            facts[key] = SimpleNamespace(checks=[fail(
                key, f"internal error: {type(exc).__name__}: {exc}",
                "a bug: report it with SELFCAL_DEBUG=1")], latency_s=None, stamp_lag_s=None)

    threads = [threading.Thread(target=work, args=job, daemon=True) for job in jobs]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return facts


def _finish(args: argparse.Namespace, checks: list) -> int:
    from agent.doctor.check import exit_code

    code = exit_code(checks)
    if args.json:
        print(json.dumps({"schema": 1, "exit": code, "checks": [c.to_json() for c in checks]},
                         indent=2))
    else:
        counts = {s: sum(c.status == s for c in checks) for s in ("ok", "warn", "FAIL")}
        print(f"{counts['ok']} ok, {counts['warn']} warn, {counts['FAIL']} FAIL")
    return code
