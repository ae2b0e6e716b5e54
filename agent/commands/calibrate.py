"""`selfcal calibrate LOG --robot ROBOT.toml --output RESULT.json [--report DIR]`.

The engine, the log reader and the plots are imported inside ``run``: `selfcal --help`
imports every command module and must start fast.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from contract.robotcheck import PAIRINGS  # calib.pairs.STRATEGIES, without numpy

if TYPE_CHECKING:
    from calib.calibrate import Result, Settings
    from contract.robotfile import RobotSpec

EXIT_OK, EXIT_BAD_INPUT, EXIT_INSUFFICIENT = 0, 2, 3


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("calibrate", help="calibrate odometry and laser pose from an MCAP log")
    p.add_argument("log", type=Path, help="MCAP log in the selfcal log contract")
    p.add_argument("--robot", type=Path, required=True, help="robot file (TOML)")
    p.add_argument("--output", type=Path, required=True, help="result JSON to write")
    p.add_argument("--report", type=Path, help="directory for PNG plots")
    p.add_argument("--pairing", choices=PAIRINGS, help="pairing strategy (default: consecutive)")
    p.add_argument("--segment-length", type=float, help="metres between key instants")
    p.add_argument(
        "--workers", type=int, metavar="N",
        help="processes matching scan pairs (default: every core; 1: this process only)",
    )
    p.add_argument("--quiet", action="store_true", help="no summary, no progress")
    p.set_defaults(func=run)


def settings_for(args: argparse.Namespace, spec: RobotSpec) -> Settings:
    """Defaults, then the robot file's [calibration] table, then command-line options."""
    from dataclasses import replace

    from calib.calibrate import settings_from_spec, settings_from_table

    table: dict = {}
    if args.pairing:
        table["pairing"] = args.pairing
    if args.segment_length:
        table["segment_length"] = args.segment_length
    settings = settings_from_table(table, settings_from_spec(spec))
    workers = args.workers if args.workers else len(os.sched_getaffinity(0))
    return replace(settings, match=replace(settings.match, workers=max(1, workers)))


def warn(spec: RobotSpec) -> None:
    """Print the robot file's warnings (suspicious values) to stderr."""
    for text in spec.warnings:
        print(f"selfcal: warning: {spec.path or 'robot file'}: {text}", file=sys.stderr)


def write_result(result: Result, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result.to_json(), indent=2) + "\n", encoding="utf-8")


def run(args: argparse.Namespace) -> int:
    started = time.perf_counter()
    from agent.progress import TerminalProgress
    from calib.calibrate import InsufficientData, calibrate
    from contract.log import load_log
    from contract.mcap_source import LogError
    from contract.robotfile import RobotFileError, load_robot

    try:
        spec = load_robot(args.robot)
        warn(spec)
        settings = settings_for(args, spec)
        log = load_log(args.log, spec)
        read_s = time.perf_counter() - started
    except (RobotFileError, LogError) as exc:
        print(f"selfcal: bad input: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    progress = None if args.quiet else TerminalProgress()
    try:
        result = calibrate(log, spec, settings, progress)
        code = EXIT_OK
    except InsufficientData as exc:
        print(f"selfcal: data not sufficient to calibrate: {exc}", file=sys.stderr)
        if exc.result is None:
            return EXIT_INSUFFICIENT
        result, code = exc.result, EXIT_INSUFFICIENT
    finally:
        if progress:
            progress.close()
    # The time a user waits: log reading included.
    result.timing = {"read_s": read_s, **result.timing}
    result.elapsed_s = time.perf_counter() - started
    write_result(result, args.output)
    if args.report:
        from calib.report import write_plots

        write_plots(result, args.report)
    if not args.quiet:
        from calib.report import summary

        print(summary(result))
    return code
