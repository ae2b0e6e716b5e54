"""Several lasers (issue 23): a front and a rear 270-deg scanner at the corners (yaws +45
and -135 deg), each laser alone beside both together, on a tricycle and a differential.

    python -m bench.bench_lasers [--seeds N] [--cross-only] [--output FILE.json]

Per model and configuration: the largest error over tolerance of the kinematic and the
laser parameters, the share of estimated parameters whose truth lies inside the reported
2 sigma, and the kinematic parameters' mean 1-sigma (both should be no worse than either
laser alone). Each seed is one simulated drive, calibrated four times (front, rear, both,
and both without cross-laser matching; ``--cross-only``: the last two). For both lasers,
with and without cross-laser matching: the rear laser's pose in the front one's frame,
its error against the truth and its reported 1-sigma, and the cross matches used.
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
from calib.settings import Settings
from contract.arrays import JointSamples, LogData, Scans
from contract.params import laser_of
from contract.result import Result
from contract.robotfile import RobotFile, parse_robot
from contract.se2 import relative, wrap
from drivers.sim.lasers import corner_pair
from drivers.sim.simulate import SimConfig, robot_toml, simulate
from drivers.sim.truth import tolerance

MODELS = ("tricycle", "differential")
NO_CROSS = "front+rear, no cross"
# (label, lasers, cross-laser matching)
CONFIGS = (("front", ("front",), True), ("rear", ("rear",), True),
           ("front+rear", ("front", "rear"), True), (NO_CROSS, ("front", "rear"), False))
RELATIVE = ("x", "y", "yaw")


def only(spec: RobotFile, names: tuple[str, ...]) -> RobotFile:
    """The robot file with only the lasers ``names`` (the others' keys left out)."""
    keep = {n: v for n, v in spec.initial.items() if laser_of(n) in (None, *names)}
    return replace(
        spec,
        lasers={n: spec.lasers[n] for n in names},
        initial=keep,
        bounds={n: spec.bounds[n] for n in keep},
    )


def _relative(result: Result, true: dict[str, float]) -> dict:
    """The rear laser's pose in the front one's frame: error, 1-sigma, cross matches."""
    cross = result.to_json()["cross_laser_matching"]
    (pair,) = cross["lasers"]
    pose = {n: np.array([true[f"{n}.laser_{k}"] for k in RELATIVE]) for n in ("front", "rear")}
    truth = relative(pose["front"], pose["rear"])
    err = np.array([pair["relative_pose"][k] for k in RELATIVE]) - truth
    err[2] = wrap(err[2])
    return {"relative_error": dict(zip(RELATIVE, err.tolist(), strict=True)),
            "relative_sigma": pair["relative_sigma"], "cross_pairs": cross["pairs"],
            "cross_used": cross["used"]}


def run_case(model: str, seed: int, configs: tuple = CONFIGS) -> list[dict]:
    """One drive, calibrated with each laser alone and with both (with and without
    cross-laser matching)."""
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
    for label, names, cross in configs:
        sub = only(spec, names)
        log = LogData(joints, lasers={n: scans[n] for n in names})
        result: Result | None
        try:
            result = calibrate(log, sub, replace(Settings(), cross_laser_matching=cross))
        except InsufficientData as exc:
            result = exc.args[1] if len(exc.args) > 1 else None
        row: dict = {"model": model, "seed": seed, "lasers": label}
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
            **(_relative(result, sim.true) if len(names) == 2 else {}),
        })
    return rows


def _present(rows: list[dict]) -> list[str]:
    return [c[0] for c in CONFIGS if any(r["lasers"] == c[0] for r in rows)]


def _summary(rows: list[dict]) -> list[str]:
    lines = [
        "| model | lasers | runs | worst kinematic error / tol | worst laser error / tol "
        "| inside 2 sigma | mean kinematic 1-sigma / tol | s per run |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for model in MODELS:
        for key in _present(rows):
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
        for key in _present(rows):
            mine = [r for r in ok if r["lasers"] == key]
            cells = [f"{np.mean([r['sigma'][n] for r in mine]):.3g}" for n in names]
            lines.append(f"| {key} | " + " | ".join(cells) + " |")
    return lines


def _relative_table(rows: list[dict]) -> list[str]:
    """Both lasers, with and without cross-laser matching: the rear laser's pose in the
    front one's frame, its worst error, mean 1-sigma and 2-sigma coverage."""
    lines = ["", "rear laser's pose in the front laser's frame (both lasers)", "",
             "| model | cross matching | runs | cross matches used | worst error x, y (mm) "
             "| worst error yaw (deg) | mean 1-sigma x, y (mm) | mean 1-sigma yaw (deg) "
             "| inside 2 sigma |",
             "|---|---|---|---|---|---|---|---|---|"]
    for model in MODELS:
        for key, cross in (("front+rear", "used"), (NO_CROSS, "off")):
            ok = [r for r in rows if r["model"] == model and r["lasers"] == key
                  and not r["failed"]]
            if not ok:
                continue
            err = np.array([[r["relative_error"][k] for k in RELATIVE] for r in ok])
            sd = np.array([[r["relative_sigma"][k] for k in RELATIVE] for r in ok])
            used = [r["cross_pairs"] for r in ok]
            lines.append(
                f"| {model} | {cross} | {len(ok)} | {min(used)}-{max(used)} | "
                f"{np.abs(err[:, :2]).max() * 1e3:.3f} | "
                f"{np.degrees(np.abs(err[:, 2]).max()):.4f} | "
                f"{sd[:, :2].mean() * 1e3:.3f} | {np.degrees(sd[:, 2].mean()):.4f} | "
                f"{np.mean(np.abs(err) <= 2 * sd):.0%} |"
            )
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--cross-only", action="store_true",
                    help="only both lasers, with and without cross-laser matching")
    ap.add_argument("--output", type=Path)
    args = ap.parse_args(argv)
    configs = CONFIGS[2:] if args.cross_only else CONFIGS
    rows = []
    for model in MODELS:
        for seed in range(args.seeds):
            print(f"{model} seed {seed} ...", file=sys.stderr, flush=True)
            rows += run_case(model, seed, configs)
    if args.output:
        args.output.write_text(json.dumps(rows, indent=1), encoding="utf-8")
    print("\n".join(_summary(rows) + _sigma_table(rows) + _relative_table(rows)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
