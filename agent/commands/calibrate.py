"""`selfcal calibrate LOG --robot ROBOT.toml --output RESULT.json [--report DIR]`.

Every output path is checked before the work starts (exit 2, the message names it); after
the work the summary is printed first, then the JSON and the other files are written
atomically. A file that still cannot be written is reported, and the result JSON goes to
a fallback file (or stdout) so that a finished calibration is never lost (exit 4).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import tomllib
from dataclasses import asdict, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

from agent.argtypes import positive_float, positive_int
from agent.outputs import (
    OutputError,
    atomic_write,
    check_directory,
    check_file,
    write_with_fallback,
)
from agent.states import ExitCode
from contract.choices import PAIRINGS

if TYPE_CHECKING:
    from contextlib import ExitStack

    from calib.calibrate import Result, Settings
    from contract.robotfile import RobotFile


# Files written beside the result when asked for: option dest -> (metavar, what it holds).
EXPORTS = {
    "ros_params": (
        "FILE.yaml",
        "also write the calibrated parameters as a ROS 2 parameter file "
        "(ros__parameters; SI, rad) (default: none)",
    ),
    "calibration_toml": (
        "FILE.toml",
        "also write an [initial] table with the calibrated values in the robot file's "
        "keys and units (default: none)",
    ),
    "urdf_snippet": (
        "FILE.urdf", "also write the laser's pose as a fixed URDF joint (default: none)"
    ),
    "tf_static": (
        "FILE.json",
        "also write the laser's pose as a tf2_msgs/msg/TFMessage for /tf_static, "
        "as JSON (default: none)",
    ),
}


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("calibrate", help="calibrate odometry and laser pose from an MCAP log")
    p.add_argument(
        "log", type=Path, help="MCAP log in the selfcal log contract, or a ROS 2 bag directory"
    )
    p.add_argument("--robot", type=Path, required=True, help="robot file (TOML)")
    p.add_argument("--output", type=Path, required=True, help="result JSON to write")
    p.add_argument("--report", type=Path, help="directory for PNG plots (default: no plots)")
    p.add_argument(
        "--pairing", choices=PAIRINGS, help="pairing strategy (default: the robot file's, "
        f"else {PAIRINGS[0]})"
    )
    p.add_argument(
        "--segment-length",
        type=positive_float,
        help="metres of travel between key instants (default: the robot file's, else "
        "chosen from the data)",
    )
    p.add_argument(
        "--workers", type=positive_int, metavar="N",
        help="processes matching scan pairs (default: every core; 1: this process only)",
    )
    for dest, (metavar, text) in EXPORTS.items():
        p.add_argument("--" + dest.replace("_", "-"), type=Path, metavar=metavar, help=text)
        if dest == "ros_params":
            p.add_argument(
                "--ros-node", default="/**", help="node name the --ros-params file is for",
            )
    p.add_argument("--base-frame", default="base_link", help="the robot frame of the exports")
    p.add_argument(
        "--laser-frame",
        help="the laser frame of the exports (default: [nav350] frame_id, else 'laser')",
    )
    p.add_argument(
        "--start", metavar="T",
        help="calibrate from T: seconds from the log's start, or ISO-8601 UTC "
        "(default: the log's start)",
    )
    p.add_argument(
        "--end", metavar="T",
        help="calibrate up to T: seconds from the log's start, or ISO-8601 UTC "
        "(default: the log's end)",
    )
    p.add_argument(
        "--manoeuvre", type=positive_int, metavar="N",
        help="calibrate the N-th manoeuvre the agent's detector finds in the log (1 = the "
        "first; selfcal inspect lists them), plus [agent] window_margin_s (default: none)",
    )
    p.add_argument("--quiet", action="store_true", help="no summary, no progress")
    p.set_defaults(func=run)


def settings_for(args: argparse.Namespace, spec: RobotFile) -> Settings:
    """Defaults, then the robot file's [calibration] table, then command-line options."""
    from calib.calibrate import settings_from_spec, settings_from_table

    table: dict = {}
    if args.pairing is not None:
        table["pairing"] = args.pairing
    if args.segment_length is not None:
        table["segment_length"] = args.segment_length
    settings = settings_from_table(table, settings_from_spec(spec))
    workers = args.workers or len(os.sched_getaffinity(0))
    return replace(settings, match=replace(settings.match, workers=workers))


def warn(spec: RobotFile) -> None:
    """Print the robot file's warnings (suspicious values) to stderr."""
    for text in spec.warnings:
        print(f"selfcal: warning: {spec.path or 'robot file'}: {text}", file=sys.stderr)


def result_json(result: Result, extra: dict[str, Any] | None = None) -> str:
    """The result document: Result.to_json() plus extra top-level keys (never replacing)."""
    doc = result.to_json()
    for key, value in (extra or {}).items():
        doc.setdefault(key, value)
    return json.dumps(doc, indent=2) + "\n"


def check_outputs(args: argparse.Namespace) -> None:
    """Raise OutputError naming the first requested output that cannot be written."""
    check_file(args.output)
    for dest in EXPORTS:
        if getattr(args, dest, None) is not None:
            check_file(getattr(args, dest))
    if args.report is not None:
        check_directory(args.report)


def _exports(args: argparse.Namespace, result: Result, spec: RobotFile) -> dict[Path, str]:
    """The export files asked for and their text."""
    from agent.exports import (
        calibration_toml,
        degree_keys,
        laser_frames,
        ros_params_yaml,
        tf_static,
        urdf_snippet,
    )

    out: dict[Path, str] = {}
    params = result.parameters
    laser = args.laser_frame or spec.sections.get("nav350", {}).get("frame_id", "laser")
    if args.ros_params is not None:
        out[args.ros_params] = ros_params_yaml(params, args.ros_node)
    if args.calibration_toml is not None:
        try:
            doc = tomllib.loads(args.robot.read_text(encoding="utf-8"))
        except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError):
            doc = None
        out[args.calibration_toml] = calibration_toml(params, spec, degree_keys(doc))
    frames = laser_frames(spec, laser)  # several lasers: one frame each
    if args.urdf_snippet is not None:
        out[args.urdf_snippet] = "".join(
            urdf_snippet(params, args.base_frame, frame, name) for name, frame in frames.items()
        )
    if args.tf_static is not None:
        stamp = result_stamp_ns()
        msg = tf_static(params, args.base_frame, laser, stamp, frames)
        out[args.tf_static] = json.dumps(msg, indent=2) + "\n"
    return out


def result_stamp_ns() -> int:
    """Host time now, in ns (the stamp of exported transforms)."""
    return time.time_ns()


def _settings_dict(settings: Settings) -> dict[str, Any]:
    return {k: v for k, v in asdict(settings).items() if not isinstance(v, dict)}


def run(args: argparse.Namespace) -> int:
    from contextlib import ExitStack

    with ExitStack() as workers:
        return _run(args, workers)


def _run(args: argparse.Namespace, workers: ExitStack) -> int:
    from agent.progress import TerminalProgress
    from agent.provenance import data_span, provenance
    from agent.robotfile import RobotFileError, load_robot
    from agent.windows import WindowError, choose_window, window_data
    from calib.calibrate import InsufficientData, calibrate
    from calib.motions import match_workers
    from calib.summary import summary
    from contract.log import load_log
    from contract.mcap_reader import LogError

    started_at = datetime.now(UTC)
    started = time.perf_counter()
    try:
        check_outputs(args)
    except OutputError as exc:
        print(f"selfcal: bad output: {exc}", file=sys.stderr)
        return ExitCode.BAD_INPUT
    try:
        spec = load_robot(args.robot)
        warn(spec)
        settings = settings_for(args, spec)
        # The matching processes start now, while the log is read (their start-up
        # hidden), and are closed as soon as the calibration is done.
        ahead = workers.enter_context(match_workers(settings.match))
        log = load_log(args.log, spec)
        log_start = data_span(log)[0]
        window = choose_window(
            log, spec, start=args.start, end=args.end, manoeuvre=args.manoeuvre
        )
        if window is not None:
            log = window_data(log, window)
        read_s = time.perf_counter() - started
    except (RobotFileError, LogError, WindowError) as exc:
        print(f"selfcal: bad input: {exc}", file=sys.stderr)
        return ExitCode.BAD_INPUT
    except OSError as exc:
        print(f"selfcal: bad input: {exc.filename}: {exc.strerror or exc}", file=sys.stderr)
        return ExitCode.BAD_INPUT
    progress = None if args.quiet else TerminalProgress()
    try:
        result = calibrate(log, spec, settings, progress)
        code = ExitCode.OK
    except InsufficientData as exc:
        if progress:
            progress.close()
        print(f"selfcal: data not sufficient to calibrate: {exc}", file=sys.stderr)
        if exc.result is None:
            return ExitCode.INSUFFICIENT
        result, code = exc.result, ExitCode.INSUFFICIENT
    finally:
        if progress:
            progress.close()
        workers.close()
        if ahead is not None and ahead.error is not None:
            print(f"selfcal: note: the pairs were matched in this process alone, the matching "
                  f"workers failed: {ahead.error!r}", file=sys.stderr)
    # The time a user waits: log reading included.
    result = result.with_reading(read_s, time.perf_counter() - started)
    if not args.quiet:
        print(summary(result), flush=True)
    prov = provenance(
        args.log, args.robot, spec, log, started_at, settings=_settings_dict(settings)
    )
    if window is not None:
        prov["window"] = window.to_json(log_start)
    extra = {"provenance": prov}
    return save(args, result, spec, code, extra)


def save(
    args: argparse.Namespace, result: Result, spec: RobotFile, code: int, extra: dict[str, Any]
) -> int:
    """Write the result, exports and plots; a failure is a message, never a lost result."""
    failed = False
    text = result_json(result, extra)
    where, error = write_with_fallback(args.output, text)
    if error:
        failed = True
        if where is not None:
            print(f"selfcal: {error}; the result is in {where}", file=sys.stderr)
        else:
            print(f"selfcal: {error}, and no fallback file either; the result:", file=sys.stderr)
            sys.stdout.write(text)
    if code == ExitCode.OK:
        for path, body in _exports(args, result, spec).items():
            try:
                atomic_write(path, body)
            except OSError as exc:
                failed = True
                print(f"selfcal: cannot write {path} ({exc.strerror or exc})", file=sys.stderr)
    elif any(getattr(args, dest, None) is not None for dest in EXPORTS):
        print("selfcal: no exports written: the calibration is not usable", file=sys.stderr)
    if args.report is not None:
        from calib.report import write_plots  # Matplotlib (~0.7 s): only for plots asked for

        try:
            write_plots(result, args.report)
        except OSError as exc:
            failed = True
            print(
                f"selfcal: cannot write the plots in {args.report} ({exc.strerror or exc})",
                file=sys.stderr,
            )
    if failed and code == ExitCode.OK:
        return ExitCode.OUTPUT
    return code
