"""Accuracy against simulator truth: Monte Carlo over seeds and conditions, and repeatability.

    python -m bench.accuracy [--seeds N] [--jobs J] [--geometries-only]

Conditions: both models x range noise (5, 10, 20 mm) x clutter (a walking person and 1%
outlier beams) off/on x time offset off/on (estimated when on). Per parameter: mean error,
std, worst case, share within the issue's tolerance, and how often the truth lies inside
the reported 2-sigma interval. Repeatability: 5 runs of ONE true robot (different seeds,
so different room, noise and person), the std per parameter beside the reference's.
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys

from bench.common import (
    SUMMARY_HEADERS,
    Case,
    calibrate_case,
    parallel,
    save_json,
    sim_config,
    summarise,
    summary_rows,
    table,
    unit,
)
from drivers.sim.simulate import REFERENCE

MODELS = ("tricycle", "differential")
NOISE = (0.005, 0.01, 0.02)
# The reference's repeatability (docs/method.md, std over 5 runs of the real robot), SI and rad.
REFERENCE_STD = {
    "wheel_diameter": 0.00164,
    "wheelbase": 0.00546,
    "steering_offset": 0.0,
    "laser_x": 0.0153,
    "laser_y": 0.0178,
    "laser_yaw": math.radians(0.56),
}

GEOMETRIES = ("ackermann", "ackermann_dual", "skid_steer", "mecanum", "tricycle_asymmetric")
GEOMETRY_SEEDS = 3


def grid(seeds: int, first_seed: int = 100) -> list[Case]:
    """All conditions, ``seeds`` seeds each (distinct seeds, so distinct true robots)."""
    cases = []
    seed = first_seed
    for model, noise, clutter, offset in itertools.product(
        MODELS, NOISE, (False, True), (False, True)
    ):
        for _ in range(seeds):
            cases.append(Case(sim_config(model, seed, noise, clutter, offset)))
            seed += 1
    return cases


def geometry_cases(seeds: int = GEOMETRY_SEEDS, first_seed: int = 500) -> list[Case]:
    """Each further model, ``seeds`` runs with clutter: noise 5/10/20 mm in turn, the time
    offset estimated on every odd run."""
    return [
        Case(sim_config(m, first_seed + 10 * i + k, NOISE[k % 3], True, k % 2 == 1))
        for i, m in enumerate(GEOMETRIES)
        for k in range(seeds)
    ]


def geometries(records: list[dict]) -> dict:
    """Per-model summaries of the geometry runs."""
    out: dict = {"records": records, "by_model": {}}
    for model in GEOMETRIES:
        rs = [r for r in records if r["case"]["model"] == model]
        if rs:
            out["by_model"][model] = model_summary(rs)
    return out


def geometries_report(geo: dict) -> str:
    parts = []
    for model, m in geo["by_model"].items():
        worst = max(m["summary"].items(), key=lambda kv: kv[1]["worst"] / kv[1]["tolerance"])
        parts.append(
            f"\nAccuracy, {model}: {m['runs']} runs (clutter on, noise 5/10/20 mm), "
            f"{len(m['failures'])} failed, worst {worst[0]} "
            f"{worst[1]['worst'] / worst[1]['tolerance']:.2f} of its tolerance, "
            f"{m['mean_wall_s']:.0f} s a run"
        )
        parts.append(table(SUMMARY_HEADERS, summary_rows(m["summary"])))
        parts += [f"  failed: {f}" for f in m["failures"]]
    return "\n".join(parts)


def urg_grid(seeds: int, first_seed: int = 500) -> list[Case]:
    """The 240-degree URG-04LX-like scanner (10 Hz, scans 60-140 ms apart, a 140-180 ms
    stamp lag, always estimated): both models x clutter off/on, 10 mm noise."""
    cases = []
    seed = first_seed
    for model, clutter in itertools.product(MODELS, (False, True)):
        for _ in range(seeds):
            cases.append(Case(sim_config(model, seed, 0.01, clutter, True, scanner="urg04lx")))
            seed += 1
    return cases


def urg_summary(records: list[dict], seeds: int) -> dict:
    out: dict = {"seeds_per_condition": seeds, "records": records, "by_model": {}}
    for model in MODELS:
        rs = [r for r in records if r["case"]["model"] == model]
        out["by_model"][model] = model_summary(rs)
    return out


def model_summary(rs: list[dict]) -> dict:
    """One model's runs: count, failures (with their conditions), summary, mean wall time."""
    return {
        "runs": len(rs),
        "failures": [condition(r) + ": " + r["failure"] for r in rs if r["failure"]],
        "summary": summarise(rs),
        "mean_wall_s": sum(r["wall_s"] for r in rs) / max(len(rs), 1),
    }


def condition(record: dict) -> str:
    c = record["case"]
    scanner = "urg04lx " if c["scanner"]["beams"] == 682 else ""
    return (
        f"{scanner}{c['model']} noise={c['scanner']['range_sigma'] * 1e3:.0f}mm "
        f"clutter={'on' if c['people'] else 'off'} "
        f"offset={'on' if c['estimate_time_offset'] else 'off'}"
    )


def monte_carlo(records: list[dict], seeds: int) -> dict:
    """Per-model summaries of the grid's records."""
    out: dict = {"seeds_per_condition": seeds, "records": records, "by_model": {}}
    for model in MODELS:
        rs = [r for r in records if r["case"]["model"] == model]
        by_noise = {
            f"{n * 1e3:.0f}mm": summarise(
                [r for r in rs if r["case"]["scanner"]["range_sigma"] == n]
            )
            for n in NOISE
        }
        out["by_model"][model] = {**model_summary(rs), "by_noise": by_noise}
    return out


def fixed_truth(model: str) -> tuple[tuple[str, float], ...]:
    """One true robot for the repeatability runs: 60% of the box from the guess, signs mixed."""
    ref = REFERENCE[model]
    signs = itertools.cycle((1.0, -1.0, -1.0, 1.0))
    return tuple(
        (n, v + 0.6 * ref["bounds"][n] * next(signs))
        for n, v in ref["initial"].items()
        if n != "time_offset"
    )


def repeatability_cases(runs: int, model: str = "tricycle") -> list[Case]:
    """``runs`` logs of one true robot; seeds differ (room, noise, person)."""
    truth = fixed_truth(model)
    return [Case(sim_config(model, 300 + k, clutter=True), truth=truth) for k in range(runs)]


def repeatability(records: list[dict], model: str = "tricycle") -> dict:
    """Std of the estimates over the runs of one true robot."""
    ok = [r for r in records if "parameters" in r]
    std = {}
    for n in ok[0]["parameters"] if ok else []:
        vals = [r["parameters"][n] for r in ok]
        mean = sum(vals) / len(vals)
        std[n] = math.sqrt(sum((v - mean) ** 2 for v in vals) / max(len(vals) - 1, 1))
    return {
        "model": model,
        "truth": dict(fixed_truth(model)),
        "records": records,
        "std": std,
        "reference_std": REFERENCE_STD if model == "tricycle" else {},
        "summary": summarise(records),
    }


def repeatability_rows(rep: dict) -> list[list[str]]:
    rows = []
    for n, s in rep["std"].items():
        f, u = unit(n)
        ref = rep["reference_std"].get(n)
        mean_sigma = [r["sigma"][n] for r in rep["records"] if r.get("sigma", {}).get(n)]
        rows.append(
            [
                n,
                u,
                f"{s * f:.4f}",
                f"{f * sum(mean_sigma) / len(mean_sigma):.4f}" if mean_sigma else "-",
                f"{ref * f:.3f}" if ref is not None else "-",
                f"{rep['summary'][n]['worst'] * f:.4f}" if n in rep["summary"] else "-",
            ]
        )
    return rows


REPEAT_HEADERS = (
    "parameter",
    "unit",
    "selfcal std (5 runs)",
    "mean reported σ",
    "reference std",
    "worst abs err",
)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=2, help="seeds per condition")
    ap.add_argument("--runs", type=int, default=5, help="repeatability runs")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--urg-seeds", type=int, default=2, help="seeds per 240-degree condition")
    ap.add_argument("--urg-only", action="store_true", help="only the 240-degree scanner")
    ap.add_argument("--geometries-only", action="store_true",
                    help="only the further steering geometries (issue 13)")
    args = ap.parse_args(argv)
    if args.geometries_only:
        print(geometries_report(run_geometries(args.jobs)))
        return 0
    if args.urg_only:
        print(urg_report(run_urg(args.urg_seeds, args.jobs)))
        return 0
    print(report(run(args.seeds, args.runs, args.jobs, args.urg_seeds)))
    return 0


def run_geometries(jobs: int, seeds: int = GEOMETRY_SEEDS) -> dict:
    """The further geometries' runs; logs stay in memory."""
    records = parallel(calibrate_case, [(c, None, None) for c in geometry_cases(seeds)], jobs)
    geo = geometries(records)
    save_json("geometries", geo)
    return geo


def run_urg(seeds: int, jobs: int) -> dict:
    cases = urg_grid(seeds)
    records = parallel(calibrate_case, [(c, None, None) for c in cases], jobs)
    out = urg_summary(records, seeds)
    save_json("accuracy_urg", out)
    return out


def model_section(title: str, m: dict, conditions: int, seeds: int) -> list[str]:
    """One model's summary table under its title, then its failures."""
    return [
        f"\nAccuracy, {title}: {m['runs']} runs ({conditions} conditions x {seeds} seeds), "
        f"{len(m['failures'])} failed",
        table(SUMMARY_HEADERS, summary_rows(m["summary"])),
        *(f"  failed: {f}" for f in m["failures"]),
    ]


def urg_report(urg: dict) -> str:
    parts = []
    for model, m in urg["by_model"].items():
        title = f"240-degree scanner (URG-04LX-like), {model}"
        parts += model_section(title, m, 2, urg["seeds_per_condition"])
    return "\n".join(parts)


def run(seeds: int, runs: int, jobs: int, urg_seeds: int = 2) -> dict:
    """The grids and the repeatability runs in one process pool; logs stay in memory."""
    grid_cases, rep_cases, urg_cases = grid(seeds), repeatability_cases(runs), urg_grid(urg_seeds)
    geo_cases = geometry_cases()
    items = [(c, None, None) for c in grid_cases + rep_cases + urg_cases + geo_cases]
    records = parallel(calibrate_case, items, jobs)
    n_grid, n_rep, n_urg = len(grid_cases), len(rep_cases), len(urg_cases)
    mc = monte_carlo(records[:n_grid], seeds)
    rep = repeatability(records[n_grid : n_grid + n_rep])
    urg = urg_summary(records[n_grid + n_rep : n_grid + n_rep + n_urg], urg_seeds)
    geo = geometries(records[n_grid + n_rep + n_urg :])
    save_json("accuracy", mc)
    save_json("repeatability", rep)
    save_json("accuracy_urg", urg)
    save_json("geometries", geo)
    return {"monte_carlo": mc, "repeatability": rep, "urg": urg, "geometries": geo}


def report(result: dict) -> str:
    mc, rep = result["monte_carlo"], result["repeatability"]
    parts = []
    for model, m in mc["by_model"].items():
        parts += model_section(model, m, 12, mc["seeds_per_condition"])
        rows = []
        for noise, summ in m["by_noise"].items():
            if not summ:
                continue
            worst = max(summ.items(), key=lambda kv: kv[1]["worst"] / kv[1]["tolerance"])
            cover = [v["coverage_2sigma"] for v in summ.values()]
            intol = [v["within_tolerance"] for v in summ.values()]
            rows.append(
                [
                    noise,
                    f"{worst[0]} {worst[1]['worst'] / worst[1]['tolerance']:.2f}",
                    f"{100 * min(intol):.0f}%",
                    f"{100 * sum(cover) / len(cover):.0f}% (min {100 * min(cover):.0f}%)",
                ]
            )
        parts.append(table(("range noise", "worst err/tol", "min in tol", "truth in 2σ"), rows))
    if "urg" in result:
        parts.append(urg_report(result["urg"]))
    parts.append(f"\nRepeatability, {rep['model']}: {len(rep['records'])} runs, one true robot")
    parts.append(table(REPEAT_HEADERS, repeatability_rows(rep)))
    if result.get("geometries"):
        parts.append(geometries_report(result["geometries"]))
    return "\n".join(parts)


if __name__ == "__main__":
    sys.exit(main())
