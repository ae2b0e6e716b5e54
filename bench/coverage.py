"""Coverage of the reported sigma: how often the truth lies within 1, 2, 3 sigma, and the z-score.

    python -m bench.coverage --runs N --model M --scanner nav350|urg04lx [--jobs J]

N simulated runs of one model and scanner, each a distinct seed (so a distinct true robot,
room and noise), the conditions in turn as in bench.accuracy: range noise 5/10/20 mm,
clutter (a walking person, 1 % outlier beams) on every other run, the clock offset estimated
on every other pair of runs (always on the 240-degree scanner, whose stamps lag 140-180 ms).
Per parameter: the share of runs with |error| <= k reported sigma for k = 1, 2, 3 (ideal
68.3 / 95.4 / 99.7 %, each with the binomial standard error of N runs at the ideal), and the
mean and std of z = error / sigma (ideal 0 and 1; the mean's standard error is 1/sqrt(N)).
A run that fails is counted and named, not scored.
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from bench.common import Case, calibrate_case, parallel, save_json, sim_config, table, unit

NOISE = (0.005, 0.01, 0.02)
SCANNERS = ("nav350", "urg04lx")
LEVELS = (1.0, 2.0, 3.0)
IDEAL = tuple(math.erf(k / math.sqrt(2.0)) for k in LEVELS)  # 0.683, 0.954, 0.997


def cases(model: str, scanner: str, runs: int, first_seed: int) -> list[Case]:
    """``runs`` cases of one model and scanner, the conditions in turn (module docstring)."""
    out = []
    for k in range(runs):
        offset = True if scanner == "urg04lx" else (k // 2) % 2 == 1
        config = sim_config(model, first_seed + k, NOISE[k % 3], k % 2 == 1, offset,
                            scanner=scanner)
        out.append(Case(config))
    return out


def binomial_se(p: float, n: int) -> float:
    """Standard error of a share p observed over n runs."""
    return math.sqrt(p * (1.0 - p) / n) if n else math.nan


def coverage(records: list[dict]) -> dict[str, dict[str, float]]:
    """Per parameter over the scored runs: runs, share within 1/2/3 sigma, z mean and std."""
    scored = [r for r in records if not r["failure"] and r.get("error")]
    names: list[str] = []
    for r in scored:
        names += [n for n in r["error"] if n not in names and r["sigma"].get(n)]
    out = {}
    for n in names:
        z = np.array([r["error"][n] / r["sigma"][n] for r in scored if r["sigma"].get(n)])
        row = {"runs": len(z), "z_mean": float(z.mean()),
               "z_std": float(z.std(ddof=1)) if len(z) > 1 else math.nan}
        for k in LEVELS:
            row[f"within_{k:.0f}sigma"] = float(np.mean(np.abs(z) <= k))
        out[n] = row
    return out


def report(model: str, scanner: str, records: list[dict], cov: dict) -> str:
    n = max((row["runs"] for row in cov.values()), default=0)
    heads = [f"in {k:.0f}σ (ideal {100 * p:.1f} ± {100 * binomial_se(p, n):.1f} %)"
             for k, p in zip(LEVELS, IDEAL, strict=True)]
    rows = []
    for name, row in cov.items():
        _, u = unit(name)
        cells = [f"{100 * row[f'within_{k:.0f}sigma']:.0f} %" for k in LEVELS]
        rows.append([name, u, row["runs"], *cells, f"{row['z_mean']:+.2f}", f"{row['z_std']:.2f}"])
    failed = [f"seed {r['case']['seed']}: {r['failure'][:120]}" for r in records if r["failure"]]
    lines = [
        f"**Coverage, {model}, {scanner}: {len(records)} runs, {len(failed)} failed** "
        f"(mean z ideal 0 ± {1 / math.sqrt(max(n, 1)):.2f}, std z ideal 1)",
        "",
        table(("parameter", "unit", "runs", *heads, "mean z", "std z"), rows),
    ]
    lines += [f"  failed: {f}" for f in failed]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=20, help="simulated runs (distinct seeds)")
    ap.add_argument("--model", default="differential", help="model (default: %(default)s)")
    ap.add_argument("--scanner", choices=SCANNERS, default="nav350")
    ap.add_argument("--first-seed", type=int, default=2000)
    ap.add_argument("--jobs", type=int, default=2, help="runs in parallel (default: %(default)s)")
    args = ap.parse_args(argv)
    if args.runs < 2:
        ap.error("--runs must be at least 2")
    items = [(c, None, None) for c in cases(args.model, args.scanner, args.runs, args.first_seed)]
    records = parallel(calibrate_case, items, args.jobs)
    cov = coverage(records)
    save_json(f"coverage_{args.model}_{args.scanner}",
              {"model": args.model, "scanner": args.scanner, "runs": args.runs,
               "coverage": cov, "records": records})
    print(report(args.model, args.scanner, records, cov))
    return 0


if __name__ == "__main__":
    sys.exit(main())
