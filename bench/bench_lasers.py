"""Several lasers (issue 23): a front and a rear 270-deg scanner at the corners (yaws +45
and -135 deg), each laser alone beside both together, on a tricycle and a differential.

    python -m bench.bench_lasers [--seeds N] [--output FILE.json]

Per model and configuration: the largest error over tolerance of the kinematic and the
laser parameters, the share of estimated parameters whose truth lies inside the reported
2 sigma, and the kinematic parameters' mean 1-sigma (both should be no worse than either
laser alone). Each seed is one simulated drive, calibrated three times (front, rear, both).
"""

from __future__ import annotations

import argparse
import json
import sys
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np

from calib.calibrate import InsufficientData, calibrate
from contract.arrays import JointSamples, LogData, Scans
from contract.params import laser_of
from contract.result import Result
from contract.robotfile import RobotFile, parse_robot
from drivers.sim.lasers import corner_pair
from drivers.sim.simulate import SimConfig, robot_toml, simulate
from drivers.sim.truth import tolerance

MODELS = ("tricycle", "differential")
CONFIGS = (("front",), ("rear",), ("front", "rear"))


def only(spec: RobotFile, names: tuple[str, ...]) -> RobotFile:
    """The robot file with only the lasers ``names`` (the others' keys left out)."""
    keep = {n: v for n, v in spec.initial.items() if laser_of(n) in (None, *names)}
    return replace(
        spec,
        lasers={n: spec.lasers[n] for n in names},
        initial=keep,
        bounds={n: spec.bounds[n] for n in keep},
    )


def run_case(model: str, seed: int) -> list[dict]:
    """One drive, calibrated with each laser alone and with both."""
    sim = simulate(SimConfig(model=model, seed=seed, lasers=corner_pair(rear_time_offset=0.02),
                             estimate_time_offset=True))
    spec = parse_robot(tomllib.loads(robot_toml(sim, f"{model}-{seed}")))
    joints = JointSamples(sim.joint_stamps, tuple(sim.joint_names), sim.joint_positions)
    scans = {}
    for name, la in sim.lasers.items():
        sc = la.mount.scanner
        scans[name] = Scans(la.stamps, sc.angle_min, sc.angle_increment, sc.time_increment,
                            sc.range_min, sc.range_max, la.ranges, la.mount.frame_id)
    rows = []
    for names in CONFIGS:
        sub = only(spec, names)
        log = LogData(joints, lasers={n: scans[n] for n in names})
        result: Result | None
        try:
            result = calibrate(log, sub)
        except InsufficientData as exc:
            result = exc.args[1] if len(exc.args) > 1 else None
        row: dict = {"model": model, "seed": seed, "lasers": "+".join(names)}
        if result is None:
            rows.append({**row, "failed": True})
            continue
        est = sub.estimated
        err = {n: result.parameters[n] - sim.true[n] for n in est}
        sd = {n: result.uncertainty[n] for n in est}
        rows.append({
            **row,
            "failed": False,
            "errors": err,
            "sigma": sd,
            "elapsed_s": result.elapsed_s,
        })
    return rows


def _summary(rows: list[dict]) -> list[str]:
    lines = [
        "| model | lasers | runs | worst kinematic error / tol | worst laser error / tol "
        "| inside 2 sigma | mean kinematic 1-sigma / tol | s per run |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for model in MODELS:
        for names in CONFIGS:
            key = "+".join(names)
            mine = [r for r in rows if r["model"] == model and r["lasers"] == key]
            ok = [r for r in mine if not r["failed"]]
            if not ok:
                lines.append(f"| {model} | {key} | {len(mine)} | failed | | | | |")
                continue
            kin = [abs(e) / tolerance(n) for r in ok for n, e in r["errors"].items()
                   if laser_of(n) is None]
            las = [abs(e) / tolerance(n) for r in ok for n, e in r["errors"].items()
                   if laser_of(n) is not None]
            inside = [abs(e) <= 2 * r["sigma"][n] for r in ok for n, e in r["errors"].items()
                      if r["sigma"][n] is not None]
            ksig = [r["sigma"][n] / tolerance(n) for r in ok for n in r["sigma"]
                    if laser_of(n) is None and r["sigma"][n] is not None]
            lines.append(
                f"| {model} | {key} | {len(ok)} | {max(kin):.2f} | {max(las):.2f} | "
                f"{np.mean(inside):.0%} | {np.mean(ksig):.3f} | "
                f"{np.mean([r['elapsed_s'] for r in ok]):.1f} |"
            )
    return lines


def _sigma_table(rows: list[dict]) -> list[str]:
    """Each kinematic parameter's mean 1-sigma per configuration."""
    lines = []
    for model in MODELS:
        ok = [r for r in rows if r["model"] == model and not r["failed"]]
        if not ok:
            continue
        names = [n for n in ok[0]["sigma"] if laser_of(n) is None]
        lines += ["", f"{model}: mean 1-sigma of the kinematic parameters (SI, rad)", "",
                  "| lasers | " + " | ".join(names) + " |",
                  "|---|" + "---|" * len(names)]
        for names_ in CONFIGS:
            key = "+".join(names_)
            mine = [r for r in ok if r["lasers"] == key]
            cells = [f"{np.mean([r['sigma'][n] for r in mine]):.3g}" for n in names]
            lines.append(f"| {key} | " + " | ".join(cells) + " |")
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--output", type=Path)
    args = ap.parse_args(argv)
    rows = []
    for model in MODELS:
        for seed in range(args.seeds):
            print(f"{model} seed {seed} ...", file=sys.stderr, flush=True)
            rows += run_case(model, seed)
    if args.output:
        args.output.write_text(json.dumps(rows, indent=1), encoding="utf-8")
    print("\n".join(_summary(rows) + _sigma_table(rows)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
