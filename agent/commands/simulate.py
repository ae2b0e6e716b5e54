"""`selfcal simulate` (a calibration drive into a log) and `selfcal demo` (simulate + calibrate)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the simulator and the engine are imported when a command runs
    from drivers.sim.simulate import SimConfig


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

    d = sub.add_parser("demo", help="simulate a calibration drive, calibrate it, compare")
    _add_sim_options(d)
    d.add_argument("--output-dir", type=Path, default=Path("out/demo"))
    d.set_defaults(func=run_demo)


def _config(args: argparse.Namespace) -> SimConfig:
    from drivers.sim.manoeuvre import Spiral
    from drivers.sim.scanner import ScannerModel
    from drivers.sim.simulate import SimConfig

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
    from drivers.sim.simulate import simulate, write

    paths = write(simulate(_config(args)), args.output_dir, args.name)
    for kind, path in paths.items():
        print(f"{kind:10s} {path}")
    return 0


def run_demo(args: argparse.Namespace) -> int:
    from agent.progress import TerminalProgress
    from calib.calibrate import InsufficientData, calibrate
    from calib.report import summary, write_plots
    from contract.log import load_log
    from contract.robotfile import load_robot
    from drivers.sim.simulate import simulate, write
    from drivers.sim.truth import errors, load_truth, table, within_tolerance

    print(f"simulating a {args.model} calibration drive (seed {args.seed}) ...", flush=True)
    paths = write(simulate(_config(args)), args.output_dir, "demo")
    spec = load_robot(paths["robot"])
    log = load_log(paths["log"], spec)
    print(f"log: {paths['log']}; calibrating ...", flush=True)
    progress = TerminalProgress()
    try:
        result = calibrate(log, spec, progress=progress)
    except InsufficientData as exc:
        print(f"data not sufficient to calibrate: {exc}", file=sys.stderr)
        return 3
    finally:
        progress.close()
    print(summary(result))
    errs = errors(result.parameters, load_truth(paths["truth"]), list(spec.estimated))
    print("\nagainst the simulator's ground truth:")
    print(table(errs))
    plots = write_plots(result, args.output_dir / "report")
    print("\nplots: " + ", ".join(str(p) for p in plots))
    return 0 if all(within_tolerance(errs).values()) else 1
