"""The clock offset's information: the calibration manoeuvre as driven today against the same
manoeuvre with short stops (drivers.sim.drive.model_manoeuvre's), the same seeds side by side.

    python -m bench.time_offset [--runs N] [--model M] [--scanner nav350|urg04lx]
                                [--stops S] [--pause P] [--noise SIGMA] [--first-seed K]
                                [--jobs J]

The time offset between the laser's stamps and the encoders' shows only where the robot's
speed changes within a pair: at a steady speed both ends of a pair move alike. On the plain
manoeuvre that is the start and the stop, so the offset rests on about 1.6 effective pairs
(docs/benchmarks.md). Each short stop adds a pair into rest and one out of it (the key
instants include the standstills, calib.pairs.key_instants). Per manoeuvre: the offset's
RMS error, its effective pairs (median), the share of runs with the truth within 1, 2, 3
sigma and std z; and every other parameter's RMS error relative to the plain manoeuvre's,
to show what the stops cost the rest.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import replace

import numpy as np

from bench.common import Case, describe, in_memory, parallel, save_json, sim_config, table
from bench.coverage import IDEAL, LEVELS, binomial_se, coverage
from calib.calibrate import InsufficientData, calibrate
from calib.uncertainty import bread, effective_pairs
from drivers.sim import drive as dv
from drivers.sim.simulate import SimConfig

OFFSET = "time_offset"


def manoeuvres(model: str, stops: int, pause: float) -> dict[str, dv.Drive]:
    """Model ``model``'s calibration manoeuvre, plain and with ``stops`` stops in the
    inward half and one where it turns outwards."""
    return {
        "plain": dv.model_manoeuvre(model),
        f"{stops} stops inwards, 1 at the turn": dv.model_manoeuvre(
            model, stops=stops, pause=pause
        ),
    }


def config(model: str, scanner: str, seed: int, noise: float, drive: dv.Drive) -> SimConfig:
    """One run: no clutter, the clock offset on and estimated (sim_config's for the
    scanner), driving ``drive``."""
    return replace(sim_config(model, seed, noise, False, True, scanner=scanner), drive=drive)


def run(cfg: SimConfig) -> dict:
    """Calibrate one simulated run: bench.common's record (each parameter's error and
    sigma) and the effective pairs of each (picklable for ``parallel``)."""
    log, spec, truth = in_memory(Case(cfg))
    try:
        result, failure = calibrate(log, spec), ""
    except InsufficientData as exc:
        result, failure = exc.result, str(exc)
    record = describe(None if failure else result, spec, truth)
    record.update(seed=cfg.seed, failure=failure)
    details = result.details if result is not None and not failure else None
    if details is not None and details.solution is not None and details.box is not None:
        pairs = effective_pairs(details.solution, bread(details.solution))
        record["effective_pairs"] = dict(zip(details.box.names, pairs.tolist(), strict=True))
    return record


def summary(records: list[dict]) -> dict:
    """The offset's figures (bench.coverage's coverage) and every parameter's RMS error
    over the scored runs."""
    scored = [r for r in records if not r["failure"] and r.get("error")]
    names = list(scored[0]["error"]) if scored else []
    rms = {n: math.sqrt(float(np.mean([r["error"][n] ** 2 for r in scored]))) for n in names}
    out: dict = {"runs": len(scored), "failed": len(records) - len(scored), "rms": rms}
    offset = coverage(scored).get(OFFSET)
    if offset is None:
        return out
    out.update(
        effective_pairs=float(np.median([r["effective_pairs"][OFFSET] for r in scored])),
        pairs=float(np.median([r["pairs"] for r in scored])),
        z_std=offset["z_std"],
        **{f"within_{k:.0f}sigma": offset[f"within_{k:.0f}sigma"] for k in LEVELS},
    )
    return out


def report(results: dict[str, dict]) -> str:
    """The side-by-side table: the offset per manoeuvre, the others' RMS ratio."""
    base = next(iter(results.values()))
    rows = []
    for name, s in results.items():
        if "effective_pairs" not in s:
            rows.append([name, s["runs"], "-", "-", "-", "-", "-", "-", "-", "-"])
            continue
        others = [s["rms"][n] / base["rms"][n] for n in s["rms"] if n != OFFSET
                  and base["rms"].get(n)]
        rows.append([
            name, s["runs"], f"{s['pairs']:.0f}", f"{s['effective_pairs']:.1f}",
            f"{1e3 * s['rms'][OFFSET]:.2f}",
            *(f"{100 * s[f'within_{k:.0f}sigma']:.0f} %" for k in LEVELS),
            f"{s['z_std']:.2f}", f"{min(others):.2f}-{max(others):.2f}",
        ])
    n = base["runs"]
    heads = [f"in {k:.0f}σ (±{100 * binomial_se(p, n):.1f})"
             for k, p in zip(LEVELS, IDEAL, strict=True)]
    return table(("manoeuvre", "runs", "pairs", "offset's eff. pairs", "offset RMS ms",
                  *heads, "std z", "others' RMS / plain"), rows)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=40)
    ap.add_argument("--model", default="tricycle")
    ap.add_argument("--scanner", default="urg04lx", choices=("nav350", "urg04lx"))
    ap.add_argument("--stops", type=int, default=2, help="stops in the inward half")
    ap.add_argument("--pause", type=float, default=1.0, help="s at rest at each stop")
    ap.add_argument("--noise", type=float, default=0.01, help="range noise (m)")
    ap.add_argument("--first-seed", type=int, default=6000)
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args(argv)
    if a.runs < 2 or a.stops < 1 or a.pause <= 0:
        ap.error("--runs must be at least 2, --stops at least 1 and --pause positive")
    results = {}
    for name, drive in manoeuvres(a.model, a.stops, a.pause).items():
        cfgs = [config(a.model, a.scanner, a.first_seed + k, a.noise, drive)
                for k in range(a.runs)]
        records = parallel(run, cfgs, a.jobs)
        results[name] = summary(records)
        print(f"{name}: {results[name]['runs']} runs scored, {results[name]['failed']} failed",
              file=sys.stderr, flush=True)
    print(f"{a.model}, {a.scanner}, range noise {1e3 * a.noise:.0f} mm, seeds "
          f"{a.first_seed}-{a.first_seed + a.runs - 1}:\n")
    print(report(results))
    save_json(f"time_offset_{a.model}_{a.scanner}", {"args": vars(a), "results": results})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
