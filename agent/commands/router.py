"""`selfcal router`: a Zenoh router (a session in router mode) for robots and fleet services.

Listens on ``--listen`` endpoints (default ``tcp/127.0.0.1:7447``), or as a JSON5 file says
(``--config``: TLS, user/password, access control, as for the agent). Runs until
SIGTERM/SIGINT. Exit codes: 0 stopped, 2 bad input or the endpoint cannot be opened.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
from pathlib import Path

from agent.zenoh_args import DEFAULT_ENDPOINT


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("router", help="run a zenoh router for robots and fleet services")
    p.add_argument("--listen", action="append", metavar="ENDPOINT",
                   help=f"endpoint to listen on (repeatable; default {DEFAULT_ENDPOINT})")
    p.add_argument("--connect", action="append", metavar="ENDPOINT",
                   help="another site's router to join (repeatable)")
    p.add_argument("--config", type=Path, metavar="FILE",
                   help="zenoh JSON5 configuration (TLS, credentials, access control)")
    p.set_defaults(func=run)


def router_config(args: argparse.Namespace):
    """The router's zenoh.Config: the file's (mode forced to router) or from the flags."""
    from agent.zenoh_config import session_config

    if args.config is not None:
        cfg = session_config({"config": args.config})
        cfg.insert_json5("mode", json.dumps("router"))
        if args.listen:
            cfg.insert_json5("listen/endpoints", json.dumps(args.listen))
        if args.connect:
            cfg.insert_json5("connect/endpoints", json.dumps(args.connect))
        return cfg
    table = {"mode": "router", "listen": args.listen or [DEFAULT_ENDPOINT]}
    if args.connect:
        table["connect"] = args.connect
    return session_config(table)


def run(args: argparse.Namespace) -> int:
    import zenoh

    try:
        config = router_config(args)
    except ValueError as exc:
        print(f"selfcal: bad input: {exc}", file=sys.stderr)
        return 2
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        session = zenoh.open(config)
    except zenoh.ZError as exc:
        print(f"selfcal: bad input: cannot start the router: {str(exc).split(' at /')[0]}",
              file=sys.stderr)
        return 2
    try:
        listening = json.loads(config.get_json("listen/endpoints") or "[]")
        print(f"router: zid {session.zid()} listening on {', '.join(map(str, listening))}",
              flush=True)
        stop.wait()
        return 0
    finally:
        session.close()
