"""`selfcal init --model MODEL [--output ROBOT.toml] [--id ID]`: a commented robot file.

Writes a complete robot file for the model (its joints, every [initial] and [bounds] key
with its unit and a typical box, [topics], and commented [nav350], [can], [agent] and
[zenoh] sections); it loads as it is. An existing file is never overwritten (exit 2).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

EXIT_OK, EXIT_BAD_INPUT = 0, 2


def register(sub: argparse._SubParsersAction) -> None:
    from contract.params import MODELS

    p = sub.add_parser("init", help="write a commented robot file for a model")
    p.add_argument("--model", required=True, choices=sorted(MODELS), help="steering geometry")
    p.add_argument("--output", type=Path, default=Path("robot.toml"), help="robot file to write")
    p.add_argument("--id", default="my-robot", help="the robot's id ([robot] id)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from agent.outputs import OutputError, atomic_write, check_file
    from agent.robotfile import RobotFileError, load_robot
    from agent.robotinit import robot_file

    out: Path = args.output
    if out.exists() or out.is_symlink():
        print(f"selfcal: bad output: {out} exists; init never overwrites a file "
              "(remove it or give another --output)", file=sys.stderr)
        return EXIT_BAD_INPUT
    if not args.id or any(c in args.id for c in "\"\\\n"):
        print(f"selfcal: bad input: --id {args.id!r} must be a plain non-empty name",
              file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        check_file(out)
    except OutputError as exc:
        print(f"selfcal: bad output: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    text = robot_file(args.model, args.id)
    try:
        atomic_write(out, text)
    except OSError as exc:
        print(f"selfcal: bad output: cannot write {out} ({exc.strerror or exc})", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        load_robot(out)
    except RobotFileError as exc:  # a bug: the generated file must load
        print(f"selfcal: internal error: the written file does not load: {exc}", file=sys.stderr)
        return 1
    print(f"wrote {out} ({args.model}); measure the values marked MEASURE, set [nav350] and "
          f"[can], then: selfcal doctor --robot {out}")
    return EXIT_OK
