"""`selfcal simulate`: a simulated calibration drive into a log, its robot file and truth."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from agent.argtypes import number
from agent.outputs import OutputError, check_directory
from agent.states import ExitCode
from contract.params import MODELS

if TYPE_CHECKING:
    from drivers.sim.simulate import SimConfig


def _name(text: str) -> str:
    """An argparse type: a plain file name stem (no directories)."""
    if not text or text in (".", "..") or "/" in text or "\\" in text or "\0" in text:
        raise argparse.ArgumentTypeError(f"must be a plain file name, got {text!r}")
    return text


def _add_sim_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--model", choices=tuple(MODELS), default="tricycle",
                   help="steering geometry (its own manoeuvre: docs/models.md)")
    p.add_argument("--seed", type=number(int, 0, None), default=1,
                   help="random seed (>= 0): the true robot, noise and people")
    p.add_argument("--people", type=number(int, 0, 50), default=1,
                   help="people walking through the room (0-50)")
    p.add_argument("--time-offset", type=number(float, -1.0, 1.0), default=0.0,
                   help="laser minus joint clock, s (-1 to 1); with --lasers corners, the "
                   "rear laser's")
    p.add_argument("--estimate-time-offset", action="store_true",
                   help="put time_offset in the robot file's box")
    p.add_argument("--time-offset-bound", type=number(float, 0.0, 1.0, strict_low=True),
                   default=0.05, help="time_offset's search half-width, s (> 0, at most 1)")
    p.add_argument("--scanner", choices=("nav350", "urg04lx"), default="nav350",
                   help="360 deg 1440 beams 8 Hz, or 240 deg 682 beams 10 Hz with scans "
                   "60-140 ms apart")
    p.add_argument("--range-sigma", type=number(float, 0.0, 1.0), default=0.01,
                   help="range noise, m (0 to 1)")
    p.add_argument("--turns", type=number(float, 0.0, 20.0, strict_low=True), default=1.58,
                   help="turns per spiral (> 0, at most 20)")
    p.add_argument("--straight", action="store_true", help="drive straight only (unobservable)")
    p.add_argument("--lasers", choices=("one", "corners"), default="one",
                   help="one scanner on /scan (--scanner), or two 270 deg scanners at the "
                   "corners, front-left at +45 deg and rear-right at -135 deg, on "
                   "/scan_front and /scan_rear ([lasers] in the robot file)")
    p.add_argument("--rear-open-beams", type=number(int, 0, 100000), default=0,
                   help="with --lasers corners: only this many beams of the rear scanner "
                   "see the room (a blocked view); 0: all")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("simulate", help="simulate a calibration drive into a log + truth")
    _add_sim_options(p)
    p.add_argument("--output-dir", type=Path, required=True,
                   help="directory for NAME.mcap, NAME.robot.toml, NAME.truth.json")
    p.add_argument("--name", type=_name, default="sim", help="file name stem")
    p.set_defaults(func=run_simulate)


def _config(args: argparse.Namespace) -> SimConfig:
    from drivers.sim.lasers import corner_pair
    from drivers.sim.manoeuvre import Spiral
    from drivers.sim.scanner import ScannerModel
    from drivers.sim.simulate import SimConfig

    same = ("model", "seed", "people", "time_offset", "estimate_time_offset", "time_offset_bound")
    lasers = corner_pair(rear_open_beams=args.rear_open_beams, rear_time_offset=args.time_offset)
    lasers = lasers if args.lasers == "corners" else ()
    return SimConfig(
        lasers=lasers,
        **{name: getattr(args, name) for name in same},  # the options named as the fields
        scanner=ScannerModel.urg04lx(range_sigma=args.range_sigma)
        if args.scanner == "urg04lx"
        else ScannerModel(range_sigma=args.range_sigma),
        spiral=Spiral(turns=args.turns, straight=args.straight),
    )


def _check_output_dir(directory: Path) -> bool:
    """Whether files can be written in ``directory``; says why not on stderr."""
    try:
        check_directory(directory)
    except OutputError as exc:
        print(f"selfcal: bad output: {exc}", file=sys.stderr)
        return False
    return True


def run_simulate(args: argparse.Namespace) -> int:
    from drivers.sim.simulate import simulate, write

    if not _check_output_dir(args.output_dir):
        return ExitCode.BAD_INPUT
    if args.rear_open_beams and args.lasers != "corners":
        print("selfcal: bad input: --rear-open-beams needs --lasers corners", file=sys.stderr)
        return ExitCode.BAD_INPUT
    paths = write(simulate(_config(args)), args.output_dir, args.name)
    for kind, path in paths.items():
        print(f"{kind:10s} {path}")
    return ExitCode.OK
