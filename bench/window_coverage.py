"""Coverage of the reported sigma on the drift watch's windows of ordinary driving.

    python -m bench.window_coverage --runs N --model M --scanner nav350|urg04lx [--jobs J]

The drift watch (agent/watch) calibrates windows of ordinary driving from the calibration
in force and judges each by z = change / sigma, so its alarms are as honest as a window's
sigma. Each of N simulated drives (``ordinary_driving``: shunting, a full circle of 2 m and
one of 1.2 m radius one way, straights; the conditions in turn as in bench.coverage) is cut
into the windows the watch would calibrate with its defaults (``[agent.watch]``: 60 s
windows every 15 s, those with enough travel and turning), each calibrated from the true
parameters as the calibration in force. Each window's error against the truth is scored
with its reported sigma as bench.coverage scores a calibration (each window's record also
keeps its pairs used and rejected, as the watch's judge reads them). Windows of one drive
overlap, so they are not independent: the binomial errors shown, computed as if they were,
are a lower bound.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass, replace

import numpy as np

from agent.watch.windows import Motion, Planner
from bench.common import Case, in_memory, parallel, save_json
from bench.coverage import SCANNERS, conditions, coverage, report
from calib.calibrate import InsufficientData, calibrate
from contract.arrays import LogData
from contract.robotfile import RobotFile
from contract.watch import WatchSection
from drivers.sim import drive as legs
from drivers.sim.truth import errors


@dataclass(frozen=True)
class Window:
    """A window the watch would plan: its bounds (log clock, ns) and why it is skipped
    ("" when it has the motion a window needs)."""

    start_ns: int
    end_ns: int
    skipped: str = ""


def planned_windows(
    log: LogData, spec: RobotFile, in_force: dict[str, float], section: WatchSection
) -> list[Window]:
    """The windows the drift watch plans over ``log``'s joint samples, as its runner does:
    a window due every ``every_s`` once ``window_s`` of driving lie behind, skipped when
    its travel or turning (odometry under the calibration in force) falls short."""
    joints = log.joints
    motion = Motion(spec.model, in_force, section.window_s + section.every_s)
    planner = Planner(section, int(joints.stamps_ns[0]))
    out = []
    for stamp, positions in zip(joints.stamps_ns, joints.positions, strict=True):
        motion.feed(int(stamp), positions)
        window = planner.due(int(stamp))
        if window is not None:
            short = planner.shortfall(*motion.between(*window))
            out.append(Window(window[0], window[1], "; ".join(short)))
    return out


def drive_case(model: str, scanner: str, seed: int, loops: int) -> Case:
    """One ordinary drive, the conditions cycling with the seed as bench.coverage's with
    its run number: range noise, clutter every other drive, the clock offset estimated."""
    config = conditions(model, scanner, seed, seed)
    return Case(replace(config, drive=legs.ordinary_driving(loops)))


def window_records(item: tuple[str, str, int, int]) -> list[dict]:
    """Simulate one drive and calibrate each of its windows (picklable)."""
    model, scanner, seed, loops = item
    log, spec, truth = in_memory(drive_case(model, scanner, seed, loops))
    in_force = {**spec.initial, **{n: truth[n] for n in spec.initial if n in truth}}
    spec = replace(spec, initial=in_force)
    records = []
    for w in planned_windows(log, spec, in_force, WatchSection()):
        base = {"case": {"seed": seed, "end_s": (w.end_ns - int(log.joints.stamps_ns[0])) * 1e-9}}
        if w.skipped:
            records.append({**base, "skipped": w.skipped})
            continue
        try:
            result = calibrate(log.between(w.start_ns, w.end_ns), spec)
        except InsufficientData as exc:
            records.append({**base, "failure": str(exc)[:200]})
            continue
        names = list(spec.estimated)
        records.append({
            **base, "failure": "", "pairs": result.pairs,
            "rejected_pairs": result.rejected_pairs,
            "error": errors(result.parameters, truth, names),
            "sigma": {n: result.uncertainty[n] for n in names if result.uncertainty.get(n)},
        })
    return records


def failure_reasons(failed: list[dict]) -> dict[str, int]:
    """How many windows failed for each reason (its first clause, most frequent first)."""
    counts: dict[str, int] = {}
    for r in failed:
        reason = r["failure"].split(" (")[0]
        counts[reason] = counts.get(reason, 0) + 1
    return dict(sorted(counts.items(), key=lambda kv: -kv[1]))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=6, help="simulated drives (distinct seeds)")
    ap.add_argument("--model", default="tricycle", help="model (default: %(default)s)")
    ap.add_argument("--scanner", choices=SCANNERS, default="nav350")
    ap.add_argument("--first-seed", type=int, default=3000)
    ap.add_argument("--loops", type=int, default=4,
                    help="ordinary loops (about 55 s each) a drive (default: %(default)s)")
    ap.add_argument("--jobs", type=int, default=2, help="drives in parallel (default: %(default)s)")
    args = ap.parse_args(argv)
    if args.runs < 1 or args.loops < 2:
        ap.error("--runs must be at least 1 and --loops at least 2 (a window is 60 s)")
    items = [(args.model, args.scanner, args.first_seed + k, args.loops)
             for k in range(args.runs)]
    records = [r for drive in parallel(window_records, items, args.jobs) for r in drive]
    skipped = [r for r in records if "skipped" in r]
    scored = [r for r in records if "skipped" not in r]
    failed = [r for r in scored if r["failure"]]
    print(f"{args.runs} drives, {len(records)} windows planned: {len(skipped)} skipped by the "
          f"watch's motion check, {len(failed)} failed, {len(scored) - len(failed)} scored\n")
    calibrated = [r for r in scored if not r["failure"]]
    cov = coverage(calibrated)
    print(report(args.model, args.scanner, calibrated, cov, " on the watch's windows"))
    for reason, count in failure_reasons(failed).items():
        print(f"  failed: {count} windows: {reason}")
    worst = max((abs(r["error"][n] / r["sigma"][n]) for r in scored if not r["failure"]
                 for n in r["sigma"]), default=float("nan"))
    print(f"\nlargest |z| of any window: {worst:.1f} "
          f"(the watch's z_threshold: {WatchSection().z_threshold:g})")
    save_json(f"window_coverage_{args.model}_{args.scanner}",
              {"model": args.model, "scanner": args.scanner, "runs": args.runs,
               "first_seed": args.first_seed, "loops": args.loops, "coverage": cov,
               "records": records, "largest_abs_z": float(np.nan_to_num(worst))})
    return 0


if __name__ == "__main__":
    sys.exit(main())
