"""Coverage of the reported sigma: how often the truth lies within 1, 2, 3 sigma, and the z-score.

    python -m bench.coverage --runs N --model M --scanner nav350|urg04lx [--jobs J] [--dump DIR]
                             [--stops S [--pause P]]
    python -m bench.coverage --combine RESULT.json [RESULT.json ...]
    python -m bench.coverage --from-dumps DIR [DIR ...] [--model M --scanner S]

N simulated runs of one model and scanner, each a distinct seed (so a distinct true robot,
room and noise), the conditions in turn as in bench.accuracy: range noise 5/10/20 mm,
clutter (a walking person, 1 % outlier beams) on every other run, the clock offset estimated
on every other pair of runs (always on the 240-degree scanner, whose stamps lag 140-180 ms).
Per parameter: the share of runs with |error| <= k reported sigma for k = 1, 2, 3 (ideal
68.3 / 95.4 / 99.7 %, each with the binomial standard error of N runs at the ideal), and the
mean and std of z = error / sigma (ideal 0 and 1; the mean's standard error is 1/sqrt(N)).
A run that fails is counted and named, not scored. ``--stops S``: every run drives the
stop-and-go manoeuvre instead (``selfcal manoeuvre --stops``: S stops of ``--pause`` s in
the inward spiral and one at the turn), on which the clock offset rests on its own pairs.

Each run's record (in bench/results/coverage_MODEL_SCANNER.json) also says why its sigma is
what it is: the Gauss-Newton and the sandwich sigma per parameter, the pairs used, the key
spacing chosen, the pair noise and the residual variance factor, and the autocorrelation of
each parameter's per-pair scores at lags 1-5. ``--dump DIR`` also writes each run's final
Jacobian, residuals and true parameters (scaled) as DIR/SEED.npz, to compare estimators of
the covariance offline, and the study's model, scanner, first seed and stops as
DIR/study.json (bench.coverage_ceiling reads them). ``--combine`` prints the tables of the
union of earlier result files (one model and scanner, each seed once), for a study run in
parts; ``--from-dumps`` those of dumped runs, their sigma assessed again by today's
estimator (the solutions are the dumped ones: an estimator change scored in seconds,
without calibrating again), named by their study.json (``--model`` and ``--scanner`` for
folders dumped before it was written).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from bench.common import Case, describe, in_memory, parallel, save_json, sim_config, table, unit
from calib.calibrate import InsufficientData, Result, calibrate
from calib.solve import Box, Solution
from calib.uncertainty import (
    andrews_bandwidth,
    assess,
    bread,
    gauss_newton,
    left_out_scores,
    newey_west,
    pair_scores,
    sandwich,
)
from contract.choices import STOP_PAUSE
from drivers.sim.simulate import SimConfig, spiral_manoeuvre

NOISE = (0.005, 0.01, 0.02)
SCANNERS = ("nav350", "urg04lx")
LEVELS = (1.0, 2.0, 3.0)
IDEAL = tuple(math.erf(k / math.sqrt(2.0)) for k in LEVELS)  # 0.683, 0.954, 0.997


def condition(scanner: str, k: int) -> tuple[float, bool, bool]:
    """Run number ``k``'s range noise (m), clutter and clock offset (module docstring): noise
    5/10/20 mm in turn, clutter every other run, the clock offset on every other pair of
    runs (on every 240-degree run)."""
    return NOISE[k % 3], k % 2 == 1, True if scanner == "urg04lx" else (k // 2) % 2 == 1


def conditions(
    model: str, scanner: str, seed: int, k: int, stops: int = 0, pause: float = STOP_PAUSE
) -> SimConfig:
    """The simulator config of run number ``k`` (:func:`condition`); with ``stops``, the
    stop-and-go manoeuvre on the same spiral."""
    noise, clutter, offset = condition(scanner, k)
    config = sim_config(model, seed, noise, clutter, offset, scanner=scanner)
    if stops <= 0:
        return config
    return replace(config, drive=spiral_manoeuvre(model, config.spiral, stops, pause))


def cases(
    model: str, scanner: str, runs: int, first_seed: int, stops: int = 0, pause: float = STOP_PAUSE
) -> list[Case]:
    """``runs`` cases of one model and scanner, the conditions in turn (module docstring)."""
    return [Case(conditions(model, scanner, first_seed + k, k, stops, pause))
            for k in range(runs)]


def sigma_before(solution: Solution) -> np.ndarray:
    """The sigma (scaled) as reported before issue 22's fix (engine a053bc8): the larger of
    the Gauss-Newton sigma and a sandwich of the plain scores, Newey-West with 2 lags."""
    b = bread(solution)
    scores = pair_scores(solution)
    meat = newey_west(scores, 3.0)  # lags 1 and 2, weights 2/3 and 1/3
    n_pairs = len(scores)
    sw = np.diag(b @ meat @ b) * n_pairs / max(n_pairs - len(solution.x), 1)
    return np.sqrt(np.maximum(sw, np.diag(gauss_newton(solution))))


def diagnosis(solution: Solution, names: list[str], half: np.ndarray) -> dict:
    """Why the sigma is what it is: Gauss-Newton, sandwich (reported) and the sigma as
    reported before (all SI), the bandwidth chosen, the scores' lag autocorrelation per
    parameter, the residual variance factor."""
    gn, sw = np.sqrt(np.diag(gauss_newton(solution))), np.sqrt(np.diag(sandwich(solution)))
    scores = pair_scores(solution)
    adjusted = left_out_scores(solution, bread(solution))
    scores = scores - scores.mean(axis=0)
    var = np.sum(scores**2, axis=0)
    acf = [np.sum(scores[k:] * scores[:-k], axis=0) / var for k in range(1, 6)]
    return {
        "sigma_gn": dict(zip(names, (gn * half).tolist(), strict=True)),
        "sigma_sandwich": dict(zip(names, (sw * half).tolist(), strict=True)),
        "sigma_before": dict(zip(names, (sigma_before(solution) * half).tolist(), strict=True)),
        "bandwidth": andrews_bandwidth(adjusted),
        "leverage_inflation": dict(zip(names, (np.sqrt(
            np.sum(adjusted**2, axis=0) / np.maximum(np.sum(scores**2, axis=0), 1e-300))
        ).tolist(), strict=True)),
        "score_acf": {n: [float(a[i]) for a in acf] for i, n in enumerate(names)},
        "sigma2": solution.sigma2,
        "sigma_position": solution.sigma_position,
        "sigma_heading": solution.sigma_heading,
    }


def coverage_case(item: tuple[Case, str | None]) -> dict:
    """Simulate and calibrate one case; its record with the diagnosis (picklable)."""
    case, dump = item
    log, spec, truth = in_memory(case)
    result: Result | None
    try:
        result, failure = calibrate(log, spec), ""
    except InsufficientData as exc:
        result, failure = exc.result, str(exc)
    record = describe(result, spec, truth)
    record.update(failure=failure, case={"seed": case.config.seed, "name": case.name})
    record["truth"] = {n: truth[n] for n in record["estimated"] if n in truth}
    details = result.details if result is not None else None
    if details is None or details.solution is None or details.box is None:
        return record
    box, solution = details.box, details.solution
    if solution.jacobian.size == 0:
        return record
    record["keys"] = result.keys if result is not None else {}
    record["diagnosis"] = diagnosis(solution, list(box.names), box.half)
    if dump:
        x_true = np.array([(truth[n] - c) / h for n, c, h in
                           zip(box.names, box.center, box.half, strict=True)])
        Path(dump).mkdir(parents=True, exist_ok=True)
        np.savez(Path(dump) / f"{case.config.seed}.npz", jacobian=solution.jacobian,
                 residuals=solution.residuals, x=solution.x, x_true=x_true, half=box.half,
                 names=np.array(box.names))
    return record


def binomial_se(p: float, n: int) -> float:
    """Standard error of a share p observed over n runs."""
    return math.sqrt(p * (1.0 - p) / n) if n else math.nan


def _sigma(record: dict, before: bool) -> dict:
    return record.get("diagnosis", {}).get("sigma_before", {}) if before else record["sigma"]


def coverage(records: list[dict], before: bool = False) -> dict[str, dict[str, float]]:
    """Per parameter over the scored runs: runs, share within 1/2/3 sigma, z mean and std;
    ``before``: of the sigma as reported before issue 22's fix (``sigma_before``)."""
    scored = [r for r in records if not r["failure"] and r.get("error")]
    names: list[str] = []
    for r in scored:
        names += [n for n in r["error"] if n not in names and _sigma(r, before).get(n)]
    out = {}
    for n in names:
        z = np.array([r["error"][n] / _sigma(r, before)[n] for r in scored
                      if _sigma(r, before).get(n)])
        row = {"runs": len(z), "z_mean": float(z.mean()),
               "z_std": float(z.std(ddof=1)) if len(z) > 1 else math.nan}
        for k in LEVELS:
            row[f"within_{k:.0f}sigma"] = float(np.mean(np.abs(z) <= k))
        out[n] = row
    return out


def report(model: str, scanner: str, records: list[dict], cov: dict, label: str = "") -> str:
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
        f"**Coverage{label}, {model}, {scanner}: {len(records)} runs, {len(failed)} failed** "
        f"(mean z ideal 0 ± {1 / math.sqrt(max(n, 1)):.2f}, std z ideal 1)",
        "",
        table(("parameter", "unit", "runs", *heads, "mean z", "std z"), rows),
    ]
    lines += [f"  failed: {f}" for f in failed]
    return "\n".join(lines)


def combine(paths: list[str]) -> tuple[str, str, list[dict]]:
    """Model, scanner and the records (each seed once) of earlier results files; ValueError
    naming the file and what is wrong with it."""
    model = scanner = ""
    records: dict[int, dict] = {}
    for path in paths:
        try:
            data = json.loads(Path(path).read_text("utf-8"))
            m, sc, recs = data["model"], data["scanner"], data["records"]
            seeds = [int(r["case"]["seed"]) for r in recs]
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise ValueError(f"{path}: not a bench.coverage result ({exc})") from None
        if model and (m, sc) != (model, scanner):
            raise ValueError(f"{path}: {m} {sc}, not {model} {scanner} as the files before it")
        model, scanner = m, sc
        records.update(zip(seeds, recs, strict=True))
    return model, scanner, [records[k] for k in sorted(records)]


@dataclass(frozen=True)
class Dump:
    """One run written by ``--dump``: its final solution, parameters and truth (scaled)."""

    seed: int
    names: list[str]
    half: np.ndarray  # each parameter's scale (SI per scaled unit)
    solution: Solution
    x_true: np.ndarray


def load_dumps(directories: list[str]) -> list[Dump]:
    """The runs dumped into ``directories`` (DIR/SEED.npz), each seed once, in seed order.
    ValueError naming an empty folder or a file that is not a dump."""
    by_seed: dict[int, Dump] = {}
    for directory in directories:
        files = sorted(Path(directory).glob("*.npz"))
        if not files:
            raise ValueError(f"{directory}: no dumped runs (SEED.npz) in it")
        for path in files:
            try:
                with np.load(path) as d:
                    names = [str(n) for n in d["names"]]
                    solution = Solution(d["x"], np.ones(len(d["residuals"]), dtype=bool),
                                        d["jacobian"], d["residuals"], 0)
                    dump = Dump(int(path.stem), names, d["half"], solution, d["x_true"])
                if not (len(names) == len(dump.half) == len(solution.x) == len(dump.x_true)
                        == solution.jacobian.shape[1]):
                    raise ValueError("its names, scales, x, truth and Jacobian disagree")
            except (OSError, ValueError, KeyError, IndexError) as exc:
                raise ValueError(f"{path}: not a bench.coverage dump ({exc})") from None
            by_seed[dump.seed] = dump
    return [by_seed[k] for k in sorted(by_seed)]


STUDY_FILE = "study.json"


def write_study(directory: str, model: str, scanner: str, first_seed: int | None = None,
                stops: int = 0) -> None:
    """Name the study whose runs are dumped into ``directory``: DIR/study.json (its model
    and scanner; its first seed, which numbers the runs' conditions, and its stops)."""
    Path(directory).mkdir(parents=True, exist_ok=True)
    study: dict = {"model": model, "scanner": scanner}
    if first_seed is not None:
        study.update(first_seed=first_seed, stops=stops)
    (Path(directory) / STUDY_FILE).write_text(json.dumps(study) + "\n")


def dumped_study(directories: list[str], model: str | None,
                 scanner: str | None) -> tuple[str, str]:
    """The model and scanner of the runs dumped into ``directories``, from their study.json,
    or ``model`` and ``scanner`` where a folder has none. ValueError where the folders
    disagree, a given name contradicts theirs, or a name is neither written nor given."""
    named: dict[str, set[str]] = {"model": set(), "scanner": set()}
    for directory in directories:
        path = Path(directory) / STUDY_FILE
        if not path.exists():
            continue
        try:
            study = json.loads(path.read_text())
            for key in named:
                named[key].add(str(study[key]))
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise ValueError(f"{path}: not a study file ({exc})") from None
    chosen = {}
    for key, given in (("model", model), ("scanner", scanner)):
        if len(named[key]) > 1:
            raise ValueError(f"the folders hold runs of more than one {key}: "
                             f"{', '.join(sorted(named[key]))}")
        written = next(iter(named[key]), None)
        if given is not None and written is not None and given != written:
            raise ValueError(f"--{key} {given}, but the dumped runs are of {written}")
        if given is None and written is None:
            raise ValueError(f"no {STUDY_FILE} names the runs' {key}: give --{key}")
        chosen[key] = given if given is not None else written
    return chosen["model"], chosen["scanner"]


def dump_record(d: Dump, sigma_scaled: np.ndarray | None = None) -> dict:
    """A dumped run's record as :func:`coverage` scores it: its error (SI) and sigma, today's
    calib.uncertainty's, or ``sigma_scaled`` (another estimator's, in scaled units)."""
    if sigma_scaled is None:
        sigma = assess(d.solution, Box(tuple(d.names), np.zeros(len(d.names)), d.half, {})).std
    else:
        sigma = dict(zip(d.names, (sigma_scaled * d.half).tolist(), strict=True))
    error = (d.solution.x - d.x_true) * d.half
    return {"case": {"seed": d.seed}, "failure": "",
            "error": dict(zip(d.names, error.tolist(), strict=True)), "sigma": sigma}


def dumped_records(directories: list[str]) -> list[dict]:
    """Records of the runs dumped by ``--dump`` (:func:`load_dumps`), their sigma
    assessed again by today's calib.uncertainty: a change of the estimator scored on the
    same solutions without calibrating again. ValueError naming a file that is not a dump."""
    records = []
    for d in load_dumps(directories):
        before = sigma_before(d.solution) * d.half
        records.append({
            **dump_record(d),
            "diagnosis": {"sigma_before": dict(zip(d.names, before.tolist(), strict=True))},
        })
    return records


def _print(model: str, scanner: str, records: list[dict]) -> tuple[dict, dict]:
    cov, before = coverage(records), coverage(records, before=True)
    print(report(model, scanner, records, cov))
    print()
    print(report(model, scanner, records, before,
                 " (same runs, the sigma as reported before issue 22's fix)"))
    return cov, before


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=20, help="simulated runs (distinct seeds)")
    ap.add_argument("--model", help="model (default: differential; --from-dumps: their own)")
    ap.add_argument("--scanner", choices=SCANNERS,
                    help="scanner (default: nav350; --from-dumps: their own)")
    ap.add_argument("--first-seed", type=int, default=2000)
    ap.add_argument("--jobs", type=int, default=2, help="runs in parallel (default: %(default)s)")
    ap.add_argument("--tag", default="", help="suffix of the results file's name")
    ap.add_argument("--stops", type=int, default=0,
                    help="stops in the inward spiral, plus one at the turn (default: none)")
    ap.add_argument("--pause", type=float, default=STOP_PAUSE,
                    help="each stop's length in s (default: %(default)s)")
    ap.add_argument("--dump", help="write each run's Jacobian and residuals to DIR/SEED.npz")
    ap.add_argument("--combine", nargs="+", metavar="JSON",
                    help="print the tables of these earlier results together; run nothing")
    ap.add_argument("--from-dumps", nargs="+", metavar="DIR",
                    help="print the tables of the runs dumped into DIR (named by its "
                    "study.json, or --model and --scanner), their sigma assessed again; "
                    "run nothing")
    args = ap.parse_args(argv)
    if args.combine or args.from_dumps:
        try:
            if args.combine:
                model, scanner, records = combine(args.combine)
            else:
                records = dumped_records(args.from_dumps)
                model, scanner = dumped_study(args.from_dumps, args.model, args.scanner)
        except ValueError as exc:
            ap.error(str(exc))
        seeds = [r["case"]["seed"] for r in records]
        print(f"{len(records)} runs, seeds {min(seeds)}-{max(seeds)}\n")
        _print(model, scanner, records)
        return 0
    args.model = args.model or "differential"
    args.scanner = args.scanner or "nav350"
    if args.runs < 2:
        ap.error("--runs must be at least 2")
    if args.stops < 0 or (args.stops and args.pause <= 0):
        ap.error("--stops must be 0 or more, and --pause positive")
    if args.dump:
        write_study(args.dump, args.model, args.scanner, args.first_seed, args.stops)
    items = [(c, args.dump) for c in cases(args.model, args.scanner, args.runs, args.first_seed,
                                           args.stops, args.pause)]
    records = parallel(coverage_case, items, args.jobs)
    cov, before = _print(args.model, args.scanner, records)
    save_json(f"coverage_{args.model}_{args.scanner}{args.tag}",
              {"model": args.model, "scanner": args.scanner, "runs": args.runs,
               "first_seed": args.first_seed, "stops": args.stops, "pause": args.pause,
               "coverage": cov, "coverage_before": before,
               "records": records})
    return 0


if __name__ == "__main__":
    sys.exit(main())
