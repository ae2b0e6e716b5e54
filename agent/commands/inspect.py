"""`selfcal inspect LOG [--robot ROBOT.toml] [--json]`: what a log holds, before calibrating.

Topics with message counts, rates and gaps, the duration; with a robot file also the
joints' ranges, the distance driven and the turning (odometry under the initial values),
the manoeuvres the agent's detector finds offline and the windows a calibration could use
(``selfcal calibrate LOG --manoeuvre N``). Exit 0, 2 on bad input.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

EXIT_OK, EXIT_BAD_INPUT = 0, 2


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("inspect", help="what a log holds: topics, rates, gaps, manoeuvres")
    p.add_argument("log", type=Path, help="MCAP log or ROS 2 bag directory")
    p.add_argument(
        "--robot", type=Path,
        help="robot file: adds joints, distance, turning, manoeuvres and windows "
        "(default: none, topics only)",
    )
    p.add_argument("--json", action="store_true", help="print the report as JSON (SI, rad)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from agent.logstats import inspect_log
    from agent.robotfile import RobotFileError, load_robot
    from contract.mcap_reader import LogError

    try:
        spec = load_robot(args.robot) if args.robot is not None else None
        report = inspect_log(args.log, spec)
    except (RobotFileError, LogError) as exc:
        print(f"selfcal: bad input: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:
        print(f"selfcal: bad input: {exc.filename}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(text(report))
    return EXIT_OK


def text(r: dict[str, Any]) -> str:
    """The report for a person (m, degrees, s)."""
    lines = [
        f"log {r['log']}: {len(r['files'])} file(s), {r['duration_s']:.1f} s "
        f"({r['start']} .. {r['end']})",
        "topics:",
    ]
    for t in r["topics"]:
        gaps = f", {t['gap_count']} gap(s)" if t["gap_count"] else ""
        lines.append(
            f"  {t['topic']:<24} {t['type']:<32} {t['count']:>7} msgs {t['rate_hz']:7.2f} Hz{gaps}"
        )
        for g in t["gaps"][:5]:
            lines.append(f"      gap at {g['start_s']:.2f} s: {g['length_s']:.2f} s")
    if "joints" not in r:
        lines.append("(give --robot for joints, distance, turning, manoeuvres and windows)")
        return "\n".join(lines)
    lines.append("joints (rad; steering in degrees too):")
    for name, j in r["joints"].items():
        lines.append(
            f"  {name:<24} {j['min']:10.3f} .. {j['max']:10.3f}  "
            f"({math.degrees(j['min']):.1f} .. {math.degrees(j['max']):.1f} deg)"
        )
    m = r["motion"]
    lines.append(
        f"driven {m['distance']:.1f} m ({m['forward']:.1f} forwards, {m['backward']:.1f} "
        f"backwards), turned {math.degrees(m['turning']):.0f} deg in all "
        f"(net {math.degrees(m['net_turn']):.0f} deg), under the robot file's initial values"
    )
    if r["manoeuvres"]:
        lines.append("manoeuvres the agent's detector finds:")
        for d in r["manoeuvres"]:
            lines.append(
                f"  {d['number']}: {d['start_s']:.1f} .. {d['end_s']:.1f} s, {d['handedness']} "
                f"inwards, turns {d['turn_in'] / (2 * math.pi):.2f} + "
                f"{d['turn_out'] / (2 * math.pi):.2f}, {d['travel']:.1f} m"
            )
    else:
        lines.append("the agent's detector finds no calibration manoeuvre in this log")
    lines.append("windows a calibration could use:")
    for w in r["windows"]:
        opts = " ".join(w["options"]) or "(no window option)"
        lines.append(f"  {w['what']}: {w['start_s']:.1f} .. {w['end_s']:.1f} s  {opts}")
    for warning in r.get("warnings", []):
        lines.append(f"warning: {warning}")
    return "\n".join(lines)
