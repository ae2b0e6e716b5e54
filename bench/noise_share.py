"""The share of a run's error that its own sensor noise does not explain (issue 22).

    python -m bench.noise_share --model M --scanner S [--worlds 30] [--draws 4]
        [--condition K] [--first-seed 2000] [--set NAME=VALUE ...] [--jobs 2] [--tag T]
    python -m bench.noise_share --compare BEFORE.json AFTER.json

A world is one of bench.coverage's runs: a seed's room, true robot and path, under the
study's condition number K (K mod 3: 5 / 10 / 20 mm of range noise; odd: clutter). Each of
its draws calibrates it again with fresh sensor noise (``SimConfig.noise_seed``: joints and
scans). Per parameter, the mean z^2 over all runs then splits in two:

- **within**: the scatter of z across a world's draws, what the noise changes;
- **fixed**: the squared mean z of each world, less its share of that scatter: what the
  world, path and truth fix and no noise draw averages away. A sigma from the residuals
  sees the first; the second only where it shows in the residuals.

Its standard error comes from a bootstrap over worlds. ``--set`` changes an engine setting
(``calib.settings.Settings`` or its ``match``: ``MatchSettings``) for every run, e.g.
``--set refine_iterations=30``; the draws' noise seeds depend only on the world and draw,
so ``--compare`` pairs two results files run by run. Results: bench/results/.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from bench.common import Case, in_memory, parallel, run_calibration, save_json, table
from bench.coverage import NOISE, SCANNERS, conditions
from calib.matching import MatchSettings
from calib.settings import Settings

BOOTSTRAP = 200


def noise_seed(seed: int, draw: int) -> int:
    """The sensor-noise seed of a world's draw (the same in every results file)."""
    return 1_000_000 + 1000 * seed + draw


def _typed(default: Any, text: str) -> Any:
    if isinstance(default, bool):
        if text.lower() not in ("true", "false"):
            raise ValueError(f"{text!r} is not true or false")
        return text.lower() == "true"
    return type(default)(text)


def parse_settings(items: list[str]) -> dict[str, dict[str, Any]]:
    """``NAME=VALUE`` items as {"top": {...}, "match": {...}} overrides, each value typed as
    its default; ValueError naming an unknown setting or a value of the wrong type."""
    top = {f.name: getattr(Settings(), f.name) for f in fields(Settings)}
    match = {f.name: getattr(MatchSettings(), f.name) for f in fields(MatchSettings)}
    out: dict[str, dict[str, Any]] = {"top": {}, "match": {}}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep:
            raise ValueError(f"--set {item!r}: not NAME=VALUE")
        where = "match" if name in match else "top" if name in top else ""
        default = match.get(name, top.get(name))
        if not where or not isinstance(default, (bool, int, float, str)):
            raise ValueError(f"--set {name}: no such engine setting (Settings or MatchSettings)")
        try:
            out[where][name] = _typed(default, text)
        except ValueError as exc:
            raise ValueError(f"--set {name}: {exc}") from None
    return out


def settings_of(overrides: dict[str, dict[str, Any]]) -> Settings:
    base = Settings()
    return replace(base, match=replace(base.match, **overrides["match"]), **overrides["top"])


def run_draw(item: tuple[str, str, int, int, int, dict]) -> dict:
    """Simulate one world's draw and calibrate it; its record (picklable)."""
    model, scanner, seed, condition, draw, overrides = item
    config = replace(conditions(model, scanner, seed, condition), noise_seed=noise_seed(seed, draw))
    record = run_calibration(*in_memory(Case(config)), settings_of(overrides))
    record.update(world=seed, draw=draw)
    return record


def _scored(records: list[dict]) -> list[dict]:
    return [r for r in records if not r["failure"] and r.get("error") and r.get("sigma")]


def _split(z_by_world: list[np.ndarray]) -> tuple[float, float, float]:
    """(mean z^2, within, fixed) of one parameter's z per world (two or more draws each)."""
    means = np.array([z.mean() for z in z_by_world])
    within = np.array([z.var(ddof=1) for z in z_by_world])
    draws = np.array([len(z) for z in z_by_world])
    total = float(np.mean(np.concatenate(z_by_world) ** 2))
    return total, float(within.mean()), float(np.mean(means**2 - within / draws))


def shares(records: list[dict], seed: int = 0) -> dict[str, dict[str, float]]:
    """Per parameter: runs, mean z^2, its within and fixed parts (module docstring) and the
    fixed part's bootstrap standard error over worlds; worlds with fewer than two scored
    draws are left out."""
    scored = _scored(records)
    worlds = sorted({r["world"] for r in scored})
    names = [n for n in (scored[0]["error"] if scored else {}) if scored[0]["sigma"].get(n)]
    rng = np.random.default_rng(seed)
    out = {}
    for n in names:
        z = {w: np.array([r["error"][n] / r["sigma"][n] for r in scored
                          if r["world"] == w and r["sigma"].get(n)]) for w in worlds}
        kept = [w for w in worlds if len(z[w]) >= 2]
        if len(kept) < 2:
            continue
        total, within, fixed = _split([z[w] for w in kept])
        boot = [_split([z[w] for w in rng.choice(kept, len(kept))])[2] for _ in range(BOOTSTRAP)]
        out[n] = {"runs": sum(len(z[w]) for w in kept), "worlds": len(kept), "z2": total,
                  "within": within, "fixed": fixed, "fixed_se": float(np.std(boot))}
    return out


def compare(before: list[dict], after: list[dict]) -> dict[str, dict[str, float]]:
    """Per parameter over the runs scored in both (paired by world and draw): the change of
    the estimate in before's sigma (mean, RMS), mean z^2 before and after, the median sigma
    ratio and the RMS error ratio after / before."""
    a = {(r["world"], r["draw"]): r for r in _scored(before)}
    b = {(r["world"], r["draw"]): r for r in _scored(after)}
    keys = sorted(set(a) & set(b))
    out: dict[str, dict[str, float]] = {}
    if not keys:
        return out
    for n in a[keys[0]]["error"]:
        pairs = [(a[k], b[k]) for k in keys if a[k]["sigma"].get(n) and b[k]["sigma"].get(n)]
        if not pairs:
            continue
        change = np.array([(y["error"][n] - x["error"][n]) / x["sigma"][n] for x, y in pairs])
        ea = np.array([x["error"][n] for x, _ in pairs])
        eb = np.array([y["error"][n] for _, y in pairs])
        out[n] = {
            "runs": len(pairs),
            "change_mean": float(change.mean()),
            "change_rms": float(np.sqrt(np.mean(change**2))),
            "z2_before": float(np.mean([(x["error"][n] / x["sigma"][n]) ** 2 for x, _ in pairs])),
            "z2_after": float(np.mean([(y["error"][n] / y["sigma"][n]) ** 2 for _, y in pairs])),
            "sigma_ratio": float(np.median([y["sigma"][n] / x["sigma"][n] for x, y in pairs])),
            "error_rms_ratio": float(np.sqrt(np.mean(eb**2) / max(np.mean(ea**2), 1e-300))),
        }
    return out


def _load(path: str) -> list[dict]:
    try:
        records = json.loads(Path(path).read_text("utf-8"))["records"]
        if not all("world" in r and "draw" in r for r in records):
            raise KeyError("a record without its world and draw")
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"{path}: not a bench.noise_share result ({exc})") from None
    return records


def _print_shares(label: str, rows: dict[str, dict[str, float]]) -> None:
    print(f"**{label}**\n")
    body = [[n, r["runs"], r["worlds"], f"{r['z2']:.2f}", f"{r['within']:.2f}",
             f"{r['fixed']:+.2f} ± {r['fixed_se']:.2f}"] for n, r in rows.items()]
    if rows:
        vals = list(rows.values())
        body.append(["pooled", "", "", f"{np.mean([r['z2'] for r in vals]):.2f}",
                     f"{np.mean([r['within'] for r in vals]):.2f}",
                     f"{np.mean([r['fixed'] for r in vals]):+.2f}"])
    print(table(("parameter", "runs", "worlds", "mean z²", "within", "fixed"), body))


def _print_compare(rows: dict[str, dict[str, float]]) -> None:
    body = [[n, r["runs"], f"{r['change_mean']:+.3f}", f"{r['change_rms']:.3f}",
             f"{r['z2_before']:.2f} -> {r['z2_after']:.2f}", f"{r['sigma_ratio']:.3f}",
             f"{r['error_rms_ratio']:.3f}"] for n, r in rows.items()]
    print(table(("parameter", "runs", "change / σ, mean", "RMS", "mean z²", "σ after / before",
                 "RMS error after / before"), body))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", default="tricycle", help="model (default: %(default)s)")
    ap.add_argument("--scanner", choices=SCANNERS, default="urg04lx")
    ap.add_argument("--worlds", type=int, default=30, help="seeds (default: %(default)s)")
    ap.add_argument("--draws", type=int, default=4, help="noise draws a world (default: 4)")
    ap.add_argument("--condition", type=int, default=2,
                    help="bench.coverage's run number: noise and clutter (default 2: 20 mm)")
    ap.add_argument("--first-seed", type=int, default=2000)
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="an engine setting for every run (Settings or MatchSettings)")
    ap.add_argument("--jobs", type=int, default=2, help="runs in parallel (default: 2)")
    ap.add_argument("--tag", default="", help="suffix of the results file's name")
    ap.add_argument("--compare", nargs=2, metavar=("BEFORE", "AFTER"),
                    help="pair two results files run by run; run nothing")
    args = ap.parse_args(argv)
    if args.compare:
        try:
            before, after = (_load(p) for p in args.compare)
        except ValueError as exc:
            ap.error(str(exc))
        _print_shares(args.compare[0], shares(before))
        _print_shares(args.compare[1], shares(after))
        print()
        _print_compare(compare(before, after))
        return 0
    if args.worlds < 2 or args.draws < 2:
        ap.error("--worlds and --draws must be at least 2")
    if args.condition < 0:
        ap.error("--condition must be 0 or more")
    try:
        overrides = parse_settings(args.set)
        settings_of(overrides)
    except (ValueError, TypeError) as exc:
        ap.error(str(exc))
    seeds = [args.first_seed + i for i in range(args.worlds)]
    items = [(args.model, args.scanner, s, args.condition, d, overrides)
             for s in seeds for d in range(args.draws)]
    records = []
    for k in range(0, len(items), 8):  # in chunks, so that a long run shows progress
        records += parallel(run_draw, items[k:k + 8], args.jobs)
        print(f"  {len(records)} of {len(items)} runs", file=sys.stderr, flush=True)
    label = (f"{args.model}, {args.scanner}, {1000 * NOISE[args.condition % 3]:.0f} mm"
             f"{', clutter' if args.condition % 2 else ''}, {args.worlds} worlds x "
             f"{args.draws} draws{', ' + ' '.join(args.set) if args.set else ''}")
    _print_shares(label, shares(records))
    failed = [r for r in records if r["failure"]]
    print(f"\n{len(failed)} of {len(records)} runs failed")
    path = save_json(f"noise_share_{args.model}_{args.scanner}{args.tag}", {
        "model": args.model, "scanner": args.scanner, "condition": args.condition,
        "settings": overrides, "records": records,
    })
    print(f"results: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
