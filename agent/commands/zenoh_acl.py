"""`selfcal zenoh-acl R --technician NAME --fleet NAME`: print a robot's zenoh ACL (JSON5)."""

from __future__ import annotations

import argparse
import sys

from agent.states import ExitCode


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("zenoh-acl", help="print the zenoh access-control block for a robot")
    p.add_argument("robot", help="the robot's id ([robot] id)")
    p.add_argument("--technician", action="append", default=[], metavar="USER",
                   help="user allowed to trigger and read (repeatable)")
    p.add_argument("--fleet", action="append", default=[], metavar="USER",
                   help="user allowed to read status and calibrations only (repeatable)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from agent.acl import acl_json5

    try:
        sys.stdout.write(acl_json5(args.robot, args.technician, args.fleet))
    except ValueError as exc:
        print(f"selfcal: bad input: {exc}", file=sys.stderr)
        return ExitCode.BAD_INPUT
    return ExitCode.OK
