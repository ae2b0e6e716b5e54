"""`selfcal trigger R [--calibrate S | --arm | --cancel | --apply ID] [--wait]`: ask a robot.

Exit codes: 0 accepted (with ``--wait``: the result was accepted and is in force), 1 refused
or the result rejected / failed / cancelled, 2 bad input, 4 no answer or no result in time.
zenoh is imported inside ``run`` so that the command starts fast.
"""

from __future__ import annotations

import argparse
import json
import queue
import sys
import time
from typing import Any

from agent.states import ExitCode, Phase, Verdict
from agent.zenoh_args import add_client_arguments

NO_ANSWER = "no answer: robot not reachable or not authorised"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("trigger", help="ask a robot to calibrate, arm, cancel or apply")
    p.add_argument("robot", help="the robot's id ([robot] id)")
    action = p.add_mutually_exclusive_group(required=True)
    action.add_argument("--calibrate", type=float, metavar="SECONDS",
                        help="calibrate the last SECONDS of driving now")
    action.add_argument("--arm", action="store_true", help="calibrate the next manoeuvre")
    action.add_argument("--cancel", action="store_true", help="cancel the running job")
    action.add_argument("--apply", metavar="ID",
                        help="apply a past accepted calibration, or a drift watch window "
                        "(its id from selfcal/R/watch) that passes the gates")
    p.add_argument("--wait", action="store_true",
                   help="follow the job's progress until its result")
    p.add_argument("--wait-timeout", type=float, default=900.0, metavar="S",
                   help="give up waiting for the result after S seconds (default 900)")
    p.add_argument("--json", action="store_true", help="print JSON lines")
    add_client_arguments(p)
    p.set_defaults(func=run)


def request_of(args: argparse.Namespace) -> dict[str, Any]:
    """The trigger payload the arguments ask for (the robot validates it)."""
    if args.calibrate is not None:
        return {"schema": 1, "action": "calibrate", "seconds": args.calibrate}
    if args.apply is not None:
        return {"schema": 1, "action": "apply", "id": args.apply}
    return {"schema": 1, "action": "arm" if args.arm else "cancel"}


def _decode(sample: Any) -> Any:
    try:
        return json.loads(sample.payload.to_bytes())
    except ValueError:
        return None


class Printer:
    """Human lines or JSON lines on stdout."""

    def __init__(self, as_json: bool) -> None:
        self.as_json = as_json

    def event(self, kind: str, body: dict[str, Any], text: str) -> None:
        print(json.dumps({"event": kind, **body}) if self.as_json else text, flush=True)


def _result_text(entry: dict[str, Any]) -> str:
    from agent.commands.watch import format_parameters  # on the run path only

    verdict = Verdict.of(entry)
    reasons = "; ".join(map(str, entry.get("reasons") or []))
    text = f"result: {entry.get('id')} {verdict}" + (f" ({reasons})" if reasons else "")
    params = format_parameters(entry.get("parameters") or {}, entry.get("uncertainty") or {})
    return text + (f"\n  {params}" if params else "")


def run(args: argparse.Namespace) -> int:
    import zenoh

    from agent.api import check_robot_id, robot_keys
    from agent.zenoh_config import client_config_from_args

    try:
        keys = robot_keys(check_robot_id(args.robot))
        config = client_config_from_args(args)
    except ValueError as exc:
        print(f"selfcal: bad input: {exc}", file=sys.stderr)
        return ExitCode.BAD_INPUT
    request = request_of(args)
    out = Printer(args.json)
    try:
        session = zenoh.open(config)
    except zenoh.ZError as exc:
        print(f"{NO_ANSWER} ({str(exc).split(' at /')[0]})", file=sys.stderr)
        return ExitCode.NO_ANSWER
    events: queue.Queue[tuple[str, Any]] = queue.Queue()
    subs = []
    try:
        if args.wait:  # before the query, so that no progress is missed
            subs = [session.declare_subscriber(
                        keys.status, lambda s: events.put(("status", _decode(s)))),
                    session.declare_subscriber(
                        keys.calibration, lambda s: events.put(("calibration", _decode(s))))]
        reply = _ask(session, keys.trigger, request, args.timeout)
        if reply is None:
            print(NO_ANSWER, file=sys.stderr)
            return ExitCode.NO_ANSWER
        if not reply.get("accepted"):
            out.event("reply", reply, f"refused: {reply.get('reason') or 'no reason given'}")
            return ExitCode.REFUSED
        job = f" (job {reply['job']})" if reply.get("job") else ""
        out.event("reply", reply, f"accepted: {reply.get('reason', '')}{job}")
        if not args.wait or request["action"] == "cancel":
            return ExitCode.OK
        return _follow(session, keys, request, reply.get("job"), events, args, out)
    finally:
        for s in subs:
            s.undeclare()
        session.close()


def _ask(session: Any, key: str, request: dict[str, Any], timeout: float) -> dict | None:
    """The robot's reply (ok or refusal) as a dict, or None when nothing came back."""
    for reply in session.get(key, payload=json.dumps(request).encode(), timeout=timeout):
        sample = reply.ok if reply.ok is not None else reply.err
        body = _decode(sample)
        if isinstance(body, dict) and "accepted" in body:
            return body
        if isinstance(body, dict) and "reason" in body:
            return {"accepted": False, "reason": body["reason"], "job": None}
    return None  # no queryable, denied by an ACL, or zenoh's "Timeout" error


def _follow(session: Any, keys: Any, request: dict[str, Any], job: str | None,
            events: queue.Queue, args: argparse.Namespace, out: Printer) -> int:
    """Print progress for ``job`` until its result; the exit code."""
    deadline = time.monotonic() + args.wait_timeout
    last_progress: Any = None
    next_poll = time.monotonic() + 2.0
    while (left := deadline - time.monotonic()) > 0:
        try:
            kind, body = events.get(timeout=min(left, 0.5))
        except queue.Empty:
            kind, body = None, None
        if kind is None and time.monotonic() >= next_poll:
            # Belt and braces: a put can be lost right after subscribing; ask the history.
            next_poll = time.monotonic() + 2.0
            kind, body = "calibration", _from_history(session, keys, job, args.timeout)
        if not isinstance(body, dict):
            continue
        if kind == "calibration" and job is not None and body.get("job") == job:
            out.event("result", body, _result_text(body))
            return 0 if body.get("accepted") else ExitCode.REFUSED
        if kind != "status":
            continue
        if request["action"] == "apply" and body.get("calibration") == request["id"]:
            out.event("applied", body, f"applied: {request['id']} is in force")
            return ExitCode.OK
        progress = body.get("progress") or {}
        if job is None or progress.get("job") != job or progress == last_progress:
            continue
        last_progress = progress
        fraction = progress.get("fraction")
        share = f" {fraction:.0%}" if isinstance(fraction, int | float) else ""
        message = f" {progress['message']}" if progress.get("message") else ""
        out.event("progress", progress,
                  f"progress: {body.get('state')}: {progress.get('phase')}{share}{message}")
        if progress.get("phase") in (Phase.FAILED, Phase.CANCELLED):
            return ExitCode.REFUSED
    print(f"no result within {args.wait_timeout:g} s", file=sys.stderr)
    return ExitCode.NO_ANSWER


def _from_history(session: Any, keys: Any, job: str | None, timeout: float) -> dict | None:
    if job is None:
        return None
    for reply in session.get(f"{keys.history}?limit=20", timeout=timeout):
        body = _decode(reply.ok) if reply.ok is not None else None
        for entry in (body or {}).get("entries", []):
            if entry.get("job") == job:
                return entry
    return None
