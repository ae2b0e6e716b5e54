"""`selfcal fleet`: the fleet-side service (store, dashboard, JSON API); see docs/fleet.md.

Exit codes: 0 stopped by SIGTERM/SIGINT, 2 bad input, 4 zenoh unreachable. The web stack
and zenoh are imported inside ``run`` so that ``selfcal --help`` stays fast.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from agent.argtypes import number, positive_float


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("fleet", help="fleet service: every robot's calibrations, a dashboard")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--connect", action="append", metavar="ENDPOINT",
                       help="join as a client of this router (repeatable; "
                            "default tcp/127.0.0.1:7447, or $ZENOH_CONFIG)")
    where.add_argument("--listen", action="append", metavar="ENDPOINT",
                       help="join as a peer listening here (repeatable)")
    where.add_argument("--zenoh-config", type=Path, metavar="FILE",
                       help="zenoh JSON5 configuration (TLS, credentials)")
    p.add_argument("--db", default="fleet.sqlite", metavar="PATH_OR_URL",
                   help="SQLite file or postgresql://user@host/db")
    p.add_argument("--http", default="127.0.0.1:8088", metavar="HOST:PORT",
                   help="where the dashboard and the JSON API listen")
    p.add_argument("--token-file", type=Path, metavar="FILE",
                   help="'NAME TOKEN' lines: technicians who may calibrate, arm, cancel, "
                        "apply (default: read-only)")
    p.add_argument("--stale-days", type=positive_float, default=180.0,
                   metavar="DAYS", help="alert when the calibration in force is older")
    p.add_argument("--status-every", type=number(float, 0.0), default=60.0, metavar="S",
                   help="keep one status a robot every S seconds (and every state change)")
    p.add_argument("--retention-days", type=positive_float,
                   default=30.0, metavar="DAYS", help="keep the status history this long")
    p.add_argument("--timeout", type=positive_float, default=5.0,
                   metavar="S", help="seconds to wait for a robot's answer to a query")
    p.add_argument("--log-level", default="info",
                   choices=["debug", "info", "warning", "error"])
    p.set_defaults(func=run)


def zenoh_config_of(args: argparse.Namespace):
    """The session's config: a peer listening, a client connecting, or a file."""
    from agent.zenoh_config import client_config, session_config

    if args.listen:
        return session_config({"mode": "peer", "listen": args.listen})
    return client_config(args.connect, args.zenoh_config)


def run(args: argparse.Namespace) -> int:
    from agent.journal import setup_logging

    setup_logging(args.log_level)
    try:
        import sqlalchemy  # noqa: F401
        import starlette  # noqa: F401
        import uvicorn  # noqa: F401

        from fleet.service import ServiceConfig, ServiceError, serve
    except ImportError as exc:
        print(f"selfcal fleet needs its web stack ({exc.name} is missing): "
              "pip install 'selfcal[fleet]'", file=sys.stderr)
        return 2

    try:
        config = zenoh_config_of(args)
    except ValueError as exc:
        print(f"selfcal: bad input: {exc}", file=sys.stderr)
        return 2
    options = ServiceConfig(db=args.db, http=args.http, token_file=args.token_file,
                      stale_days=args.stale_days, status_every_s=args.status_every,
                      retention_days=args.retention_days, query_timeout=args.timeout)
    try:
        return serve(config, options,
                     on_ready=lambda url: print(f"fleet: serving {url}", flush=True))
    except ServiceError as exc:
        prefix = "selfcal: bad input: " if exc.code == 2 else ""
        print(f"{prefix}{exc}", file=sys.stderr)
        return exc.code
