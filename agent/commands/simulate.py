"""`selfcal simulate`: a simulated calibration drive into a log, its robot file and truth."""

from __future__ import annotations

import argparse
from pathlib import Path

from drivers.sim.manoeuvre import Spiral
from drivers.sim.simulate import SimConfig, simulate, write


def _add_sim_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--model", choices=("tricycle", "differential"), default="tricycle")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--people", type=int, default=1, help="people walking through the room")
    p.add_argument("--time-offset", type=float, default=0.0, help="laser minus joint clock, s")
    p.add_argument("--estimate-time-offset", action="store_true")
    p.add_argument("--range-sigma", type=float, default=0.01, help="range noise, m")
    p.add_argument("--turns", type=float, default=1.58, help="turns per spiral")
    p.add_argument("--straight", action="store_true", help="drive straight only (unobservable)")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("simulate", help="simulate a calibration drive into a log + truth")
    _add_sim_options(p)
    p.add_argument("--output-dir", type=Path, required=True)
    p.add_argument("--name", default="sim")
    p.set_defaults(func=run_simulate)


def _config(args: argparse.Namespace) -> SimConfig:
    from drivers.sim.scanner import ScannerModel

    return SimConfig(
        model=args.model,
        seed=args.seed,
        people=args.people,
        time_offset=args.time_offset,
        estimate_time_offset=args.estimate_time_offset,
        scanner=ScannerModel(range_sigma=args.range_sigma),
        spiral=Spiral(turns=args.turns, straight=args.straight),
    )


def run_simulate(args: argparse.Namespace) -> int:
    paths = write(simulate(_config(args)), args.output_dir, args.name)
    for kind, path in paths.items():
        print(f"{kind:10s} {path}")
    return 0
