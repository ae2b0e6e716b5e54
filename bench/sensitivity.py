"""Sensitivity: accuracy vs manoeuvre length, segment length and pairing strategy.

    python -m bench.sensitivity [--seeds N] [--jobs J]

Scans: simulated tricycle logs (10 mm noise, clutter on), errors against truth, in units of
the issue's tolerance. Pose stream: the real censi_lstraight log (no truth), differences
from the published calibration in units of its published std. Plots go to docs/img/.
"""

from __future__ import annotations

import argparse
import itertools
import sys
import tempfile
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from bench.common import (
    CENSI_PATHS,
    DEFAULT_TURNS,
    REPO,
    Case,
    calibrate_case,
    censi_published,
    ensure_logs,
    load,
    parallel,
    run_calibration,
    save_json,
    sim_config,
    table,
    with_settings,
)
from calib.calibrate import Settings
from contract.choices import PAIRINGS
from drivers.sim.truth import TOLERANCE

TURNS = (0.75, 1.0, 1.58)
SEGMENTS = (0.25, 0.5, 1.0)
IMG = REPO / "docs" / "img"


def _scaled(record: dict) -> dict[str, float]:
    """|error| / tolerance per parameter (nan where the run failed)."""
    err = record.get("error", {})
    return {n: abs(e) / TOLERANCE[n] for n, e in err.items()}


def sweep(workdir: Path, seeds: int, jobs: int) -> tuple[dict, dict]:
    """Tricycle runs over turns (default settings) and segment x pairing (1.58 turns), and
    the censi log over segment x pairing, in one process pool."""
    seed_list = [500 + k for k in range(seeds)]
    default = Settings()
    base = {"segment_length": default.segment_length, "pairing": default.pairing}

    def tags(t: float) -> dict:  # the default manoeuvre's runs also serve the segment sweep
        return {"turns": t, **(base if t == DEFAULT_TURNS else {})}

    items = [
        (Case(sim_config("tricycle", s, clutter=True, turns=t)), workdir, None, tags(t))
        for t, s in itertools.product(TURNS, seed_list)
    ]
    items += [
        (
            Case(sim_config("tricycle", s, clutter=True)),
            workdir,
            with_settings(None, segment_length=seg, pairing=pair, key_selection="fixed"),
            {"segment_length": seg, "pairing": pair},
        )
        for seg, pair, s in itertools.product(SEGMENTS, PAIRINGS, seed_list)
        if {"segment_length": seg, "pairing": pair} != base
    ]
    unique = list({it[0].name: it[0] for it in items}.values())
    ensure_logs(unique, workdir, jobs)  # simulate each log once
    censi_items = [("censi", seg, pair) for seg, pair in itertools.product(SEGMENTS, PAIRINGS)]
    records = parallel(_run, items + censi_items, jobs)
    scan_res = {"seeds": seed_list, "records": records[: len(items)]}
    return scan_res, censi(records[len(items) :])


def _run(item: tuple) -> dict:
    if item[0] == "censi":
        _, seg, pair = item
        log, spec, _ = load(CENSI_PATHS)
        r = run_calibration(
            log,
            spec,
            {},
            with_settings(None, segment_length=seg, pairing=pair, key_selection="fixed"),
        )
        return {**r, "tags": {"segment_length": seg, "pairing": pair}}
    case, workdir, settings, tags = item
    return {**calibrate_case((case, workdir, settings)), "tags": tags}


def censi(records: list[dict]) -> dict:
    """The censi runs against the published calibration (in units of its published std)."""
    pub, std = censi_published()
    for r in records:
        if "parameters" in r:
            r["minus_published"] = {n: r["parameters"][n] - pub[n] for n in pub}
            r["in_published_std"] = {n: abs(r["minus_published"][n]) / std[n] for n in pub}
    return {"published": pub, "published_std": std, "records": records}


def _mean(records: list[dict], key: str, **tags: object) -> dict[str, float]:
    rs = [r for r in records if all(r["tags"].get(k) == v for k, v in tags.items())]
    names = sorted({n for r in rs for n in r.get(key, {})})
    out = {}
    for n in names:
        vals = [r[key][n] for r in rs if n in r.get(key, {})]
        out[n] = float(np.mean(vals)) if vals else float("nan")
    return out


def plots(scan_res: dict, censi_res: dict) -> list[Path]:
    IMG.mkdir(parents=True, exist_ok=True)
    for r in scan_res["records"]:
        r["scaled"] = _scaled(r)
    out = []
    fig = Figure(figsize=(6, 3.6), dpi=90)
    ax = fig.subplots()
    names = list(_mean(scan_res["records"], "scaled", turns=TURNS[-1]))
    for r in scan_res["records"]:
        r["scaled_sigma"] = {n: v / TOLERANCE[n] for n, v in r.get("sigma", {}).items() if v}
    for k, n in enumerate(names):
        err = [_mean(scan_res["records"], "scaled", turns=t).get(n) for t in TURNS]
        sig = [_mean(scan_res["records"], "scaled_sigma", turns=t).get(n) for t in TURNS]
        ax.plot(TURNS, err, "o-", color=f"C{k}", label=n)
        ax.plot(TURNS, sig, ":", color=f"C{k}")
    ax.axhline(1.0, color="k", lw=0.8, ls="--")
    ax.set(
        xlabel="spiral turns (each way)",
        ylabel="|error| (solid), σ (dotted) / tol.",
        yscale="log",
        title="tricycle: accuracy vs manoeuvre length",
    )
    ax.legend(fontsize=7)
    fig.tight_layout()
    out.append(IMG / "sensitivity_turns.png")
    fig.savefig(out[-1])

    fig = Figure(figsize=(10, 6), dpi=80)
    axes = fig.subplots(2, 3, sharey="row")
    for row, (res, key, ylabel) in enumerate(
        (
            (scan_res, "scaled", "scans: |error| / tolerance"),
            (censi_res, "in_published_std", "censi: |est - published| / std"),
        )
    ):
        for col, pair in enumerate(PAIRINGS):
            ax = axes[row, col]
            curves = {
                s: _mean(res["records"], key, segment_length=s, pairing=pair) for s in SEGMENTS
            }
            for n in sorted({n for c in curves.values() for n in c}):
                ax.plot(SEGMENTS, [curves[s].get(n, np.nan) for s in SEGMENTS], "o-", label=n)
            ax.axhline(1.0, color="k", lw=0.8, ls="--")
            ax.set(
                yscale="log",
                xticks=SEGMENTS,
                title=f"{pair}",
                xlabel="segment length (m)",
            )
            if col == 0:
                ax.set_ylabel(ylabel)
        axes[row, -1].legend(fontsize=6)
    fig.tight_layout()
    out.append(IMG / "sensitivity_segments.png")
    fig.savefig(out[-1])
    return out


def report(scan_res: dict, censi_res: dict) -> str:
    lines = ["Sensitivity (tricycle scans; |error| / tolerance, mean over seeds):"]
    rs = scan_res["records"]
    for r in rs:
        r.setdefault("scaled", _scaled(r))
    names = list(_mean(rs, "scaled", turns=TURNS[-1]))
    rows = []
    for t in TURNS:
        m = _mean(rs, "scaled", turns=t)
        sel = [r for r in rs if r["tags"].get("turns") == t]
        rows.append(
            [
                f"turns {t}",
                *(f"{m.get(n, np.nan):.2f}" for n in names),
                sum(bool(r["failure"]) for r in sel),
            ]
        )
    for seg, pair in itertools.product(SEGMENTS, PAIRINGS):
        m = _mean(rs, "scaled", segment_length=seg, pairing=pair)
        sel = [
            r
            for r in rs
            if r["tags"].get("segment_length") == seg and r["tags"].get("pairing") == pair
        ]
        rows.append(
            [
                f"{pair} {seg} m",
                *(f"{m.get(n, np.nan):.2f}" for n in names),
                sum(bool(r["failure"]) for r in sel),
            ]
        )
    lines.append(table(("setting", *names, "failed"), rows))
    lines.append("\ncensi_lstraight pose stream (|estimate - published| / published std):")
    rows = []
    pub_names = list(censi_res["published"])
    for r in censi_res["records"]:
        t = r["tags"]
        vals = r.get("in_published_std", {})
        rows.append(
            [
                f"{t['pairing']} {t['segment_length']} m",
                r.get("pairs", 0),
                *(f"{vals[n]:.1f}" if n in vals else "-" for n in pub_names),
                "ok" if not r["failure"] else "failed",
            ]
        )
    lines.append(table(("setting", "pairs", *pub_names, ""), rows))
    return "\n".join(lines)


def run(workdir: Path, seeds: int, jobs: int, plot: bool = True) -> dict:
    scan_res, censi_res = sweep(workdir, seeds, jobs)
    images = plots(scan_res, censi_res) if plot else []
    res = {"scans": scan_res, "censi": censi_res, "images": [str(p) for p in images]}
    save_json("sensitivity", res)
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--workdir", type=Path)
    ap.add_argument("--no-plots", action="store_true")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="selfcal-bench-") as tmp:
        workdir = args.workdir or Path(tmp)
        workdir.mkdir(parents=True, exist_ok=True)
        res = run(workdir, args.seeds, args.jobs, not args.no_plots)
    print(report(res["scans"], res["censi"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
