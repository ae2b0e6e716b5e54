"""Run the benchmark set: ``python -m bench.run`` (standard, < 15 min on 2 cores) or
``python -m bench.run --quick`` (< 2 min; exits 1 if accuracy, coverage or speed regress).

Results: bench/results/*.json, and a short table per benchmark on stdout.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

from bench import accuracy, reference, sensitivity, speed
from bench.common import (
    CENSI_PATHS,
    Case,
    calibrate_case,
    censi_published,
    describe,
    ensure_logs,
    load,
    run_calibration,
    save_json,
    sim_config,
    table,
    unit,
)
from bench.stages import timed_calibration
from drivers.sim.truth import TOLERANCE

# Quick-mode regression thresholds.
QUICK = {
    "tolerance_factor": 1.0,  # |error| <= factor x the tolerance (drivers/sim/truth.py)
    "per_evaluation_ratio": 1000.0,  # reference s/evaluation over selfcal s/evaluation
    "calibration_s": 8.0,  # read + calibrate a 2.5-min tricycle log (one process; ~2 s idle)
    "censi_published_std": 5.0,  # |estimate - published| in published std, real log
    "reference_evaluations": 2,  # measured reference evaluations (per-evaluation time)
    # Coverage: every quick run's every parameter within this many reported sigma (the
    # 240-degree differential, once biased by -2 to -3 sigma on its wheels, among them).
    "max_abs_z": 3.5,
}
QUICK_SEED = 1


def quick(workdir: Path, jobs: int) -> tuple[dict, list[str]]:
    """A few checks with thresholds; returns the results and the failures."""
    cases = [Case(sim_config(m, QUICK_SEED)) for m in ("tricycle", "differential")]
    cases.append(Case(sim_config("differential", QUICK_SEED, time_offset=True, scanner="urg04lx")))
    names = ["tricycle", "differential", "differential-urg04lx"]
    logs = ensure_logs(cases, workdir, jobs)
    failures: list[str] = []
    out: dict = {"thresholds": QUICK, "accuracy": {}}
    for k, (case, paths, name) in enumerate(zip(cases, logs, names, strict=True)):
        kept: list = []
        if k == 0:  # the tricycle run is also the timed one
            st = timed_calibration(paths["log"], paths["robot"], keep=kept)
            out["stages"] = st
            truth = json.loads(paths["truth"].read_text("utf-8"))["true"]
            r = describe(kept[1], kept[0], truth)
        else:
            r = calibrate_case((case, workdir, None))
        out["accuracy"][name] = r
        if r["failure"]:
            failures.append(f"{name}: calibration failed: {r['failure']}")
        for n, e in r.get("error", {}).items():
            f, u = unit(n)
            if abs(e) > QUICK["tolerance_factor"] * TOLERANCE[n]:
                failures.append(
                    f"{name} {n}: error {e * f:+.4f} {u} beyond tolerance "
                    f"{TOLERANCE[n] * f:.4f} {u}"
                )
            sigma = (r.get("sigma") or {}).get(n)
            if sigma and abs(e / sigma) > QUICK["max_abs_z"]:
                failures.append(
                    f"{name} {n}: error {e * f:+.4f} {u} is {e / sigma:+.1f} reported sigma "
                    f"(coverage: at most {QUICK['max_abs_z']})"
                )
    st = out["stages"]
    if st["total_s"] > QUICK["calibration_s"]:
        failures.append(
            f"2.5-min calibration took {st['total_s']:.1f} s > {QUICK['calibration_s']}"
        )
    log, spec, _ = load(logs[0])
    ref = reference.run_reference(log, spec, QUICK["reference_evaluations"])
    ratio = ref["per_evaluation_s"] / st["per_evaluation_s"]
    out["reference"] = {**ref, "per_evaluation_ratio": ratio}
    if ratio < QUICK["per_evaluation_ratio"]:
        failures.append(f"per-evaluation ratio {ratio:.0f} < {QUICK['per_evaluation_ratio']:.0f}")
    out["censi"] = _censi(failures)
    return out, failures


def _censi(failures: list[str]) -> dict:
    pub, std = censi_published()
    log, spec, _ = load(CENSI_PATHS)
    r = run_calibration(log, spec, {})
    if r["failure"]:
        failures.append(f"censi: calibration failed: {r['failure']}")
        return r
    r["in_published_std"] = {n: abs(r["parameters"][n] - pub[n]) / std[n] for n in pub}
    for n, k in r["in_published_std"].items():
        if k > QUICK["censi_published_std"]:
            failures.append(f"censi {n}: {k:.1f} published std from the published value")
    return r


def quick_report(res: dict) -> str:
    rows = []
    for model, r in res["accuracy"].items():
        for n, e in r.get("error", {}).items():
            f, u = unit(n)
            rows.append(
                [
                    model,
                    n,
                    u,
                    f"{e * f:+.4f}",
                    f"{TOLERANCE[n] * f:.4f}",
                    f"{(r['sigma'][n] or 0) * f:.4f}",
                    f"{e / r['sigma'][n]:+.1f}" if r["sigma"].get(n) else "",
                ]
            )
    st, ref = res["stages"], res["reference"]
    lines = [
        table(("model", "parameter", "unit", "error", "tolerance", "reported σ", "z"), rows),
        f"2.5-min tricycle: {st['total_s']:.2f} s (read {st['read_s']:.2f}, deskew "
        f"{st['deskew_s']:.2f}, match {st['match_s']:.2f}, optimise {st['optimise_s']:.2f}; "
        f"{st['evaluations']} evaluations, {st['per_evaluation_s'] * 1e6:.0f} µs each)",
        f"reference formulation: {ref['per_evaluation_s']:.2f} s/evaluation over "
        f"{ref['evaluations']} evaluations -> ratio {ref['per_evaluation_ratio']:.0f}x",
    ]
    c = res["censi"]
    if "in_published_std" in c:
        worst = max(c["in_published_std"].items(), key=lambda kv: kv[1])
        lines.append(
            f"censi pose stream: worst {worst[0]} {worst[1]:.1f} published std, "
            f"{c['pairs']} pairs, {c['wall_s']:.2f} s"
        )
    return "\n".join(lines)


def standard(workdir: Path, jobs: int, seeds: int, ref_evaluations: int) -> None:
    """Every benchmark at its standard size, each printing its table."""
    steps = (
        ("accuracy", lambda: accuracy.report(accuracy.run(seeds, 5, jobs))),
        ("sensitivity", lambda: _sensitivity(workdir, jobs)),
        ("speed", lambda: speed.report(_speed(workdir, jobs))),
        ("reference", lambda: reference.report(_reference(workdir, ref_evaluations))),
    )
    for name, step in steps:
        started = time.perf_counter()
        print(f"\n=== {name}", flush=True)
        print(step(), flush=True)
        print(f"[{name}: {time.perf_counter() - started:.0f} s]", flush=True)


def _sensitivity(workdir: Path, jobs: int) -> str:
    res = sensitivity.run(workdir, 2, jobs)
    return sensitivity.report(res["scans"], res["censi"])


def _speed(workdir: Path, jobs: int) -> dict:
    res = speed.run(workdir, speed.MINUTES, jobs)
    save_json("speed", res)
    return res


def _reference(workdir: Path, evaluations: int) -> dict:
    res = reference.compare(workdir, evaluations)
    save_json("reference", res)
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="short regression check (< 2 min)")
    ap.add_argument("--jobs", type=int, default=2, help="parallel processes for simulation")
    ap.add_argument("--seeds", type=int, default=2, help="accuracy seeds per condition")
    ap.add_argument("--reference-evaluations", type=int, default=10)
    ap.add_argument("--workdir", type=Path, help="keep simulated logs here (default: temp)")
    args = ap.parse_args(argv)
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="selfcal-bench-") as tmp:
        workdir = args.workdir or Path(tmp)
        workdir.mkdir(parents=True, exist_ok=True)
        if not args.quick:
            standard(workdir, args.jobs, args.seeds, args.reference_evaluations)
            print(f"\nstandard set: {time.perf_counter() - started:.0f} s")
            return 0
        res, failures = quick(workdir, args.jobs)
    res["failures"] = failures
    res["wall_s"] = time.perf_counter() - started
    save_json("quick", res)
    print(quick_report(res))
    print(f"quick: {res['wall_s']:.0f} s; " + ("PASS" if not failures else "FAIL"))
    for f in failures:
        print("  " + f)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
