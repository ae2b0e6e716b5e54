"""Speed and scale: calibration wall time vs log length, where the time goes, peak memory.

    python -m bench.speed [--minutes 1 2.5 5 10 20] [--jobs J]

Longer logs: more spiral turns (same radii and speed). Logs are simulated first (in
parallel), then calibrated one at a time so the timings do not compete. Stages: log
reading, deskew, scan matching, optimisation (DIRECT + polish + covariance; see
bench/stages.py). Peak memory: maxrss of the process that reads and calibrates the longest
log (target < 1 GiB), timed in a fresh process.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
from pathlib import Path

from matplotlib.figure import Figure

from bench.common import REPO, Case, ensure_logs, save_json, sim_config, table
from bench.stages import timed_calibration

MINUTES = (1.0, 2.5, 5.0, 10.0, 20.0)
MEMORY_TARGET_MB = 1024.0


def turns_for(minutes: float) -> float:
    """Spiral turns giving about ``minutes`` of driving (fit of the manoeuvre's duration)."""
    return max((60.0 * minutes - 6.2) / 95.6, 0.3)


def case_for(minutes: float) -> Case:
    return Case(sim_config("tricycle", seed=7, clutter=True, turns=round(turns_for(minutes), 3)))


def timed_in_subprocess(paths: dict[str, Path]) -> dict:
    """Stage times and maxrss (MiB) of a fresh process that reads and calibrates a log."""
    out = subprocess.run(
        [sys.executable, str(Path(__file__)), "--probe", str(paths["log"]), str(paths["robot"])],
        cwd=REPO,
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def _args(paths: dict[str, Path]) -> dict[str, Path]:
    return {"log_path": paths["log"], "robot_path": paths["robot"]}


def _probe(log_path: str, robot_path: str) -> None:
    def rss() -> float:
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KiB on Linux

    base = rss()
    stages = timed_calibration(Path(log_path), Path(robot_path))
    print(json.dumps({**stages, "imports_mb": base, "peak_mb": rss()}))


def run(workdir: Path, minutes: tuple[float, ...], jobs: int) -> dict:
    cases = [case_for(m) for m in minutes]
    logs = ensure_logs(cases, workdir, jobs)
    rows = []
    longest = max(range(len(minutes)), key=lambda k: minutes[k])
    for k, (m, c, paths) in enumerate(zip(minutes, cases, logs, strict=True)):
        # Only the longest log needs a fresh process (for its peak memory).
        st = timed_in_subprocess(paths) if k == longest else timed_calibration(**_args(paths))
        rows.append(
            {
                "minutes": m,
                "turns": c.config.spiral.turns,
                "log_mb": paths["log"].stat().st_size / 2**20,
                **st,
            }
        )
    longest = rows[longest]
    memory = {
        "minutes": longest["duration_s"] / 60.0,
        "peak_mb": longest["peak_mb"],
        "imports_mb": longest["imports_mb"],
        "target_mb": MEMORY_TARGET_MB,
    }
    res = {"runs": rows, "memory": memory}
    res["image"] = str(plot(res))
    return res


def plot(res: dict) -> Path:
    """Stacked stage times vs log length -> docs/img/speed_scale.png."""
    runs = sorted(res["runs"], key=lambda r: r["duration_s"])
    x = [r["duration_s"] / 60 for r in runs]
    fig = Figure(figsize=(6, 3.6), dpi=90)
    ax = fig.subplots()
    stages = ("read_s", "deskew_s", "match_s", "optimise_s")
    ax.stackplot(x, [[r[s] for r in runs] for s in stages], labels=[s[:-2] for s in stages])
    ax.set(
        xlabel="log length (min)",
        ylabel="wall time (s)",
        title="calibration time by stage (tricycle, 1 process)",
    )
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    path = REPO / "docs" / "img" / "speed_scale.png"
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    return path


HEADERS = (
    "log min",
    "scans",
    "pairs",
    "read s",
    "deskew s",
    "match s",
    "optimise s",
    "total s",
    "peak MiB",
    "evals",
    "µs/eval",
)


def report(res: dict) -> str:
    rows = [
        [
            f"{r['duration_s'] / 60:.1f}",
            r["scans"],
            r["pairs"],
            f"{r['read_s']:.2f}",
            f"{r['deskew_s']:.2f}",
            f"{r['match_s']:.2f}",
            f"{r['optimise_s']:.2f}",
            f"{r['total_s']:.2f}",
            f"{r['peak_mb']:.0f}" if "peak_mb" in r else "-",
            r["evaluations"],
            f"{r['per_evaluation_s'] * 1e6:.0f}",
        ]
        for r in res["runs"]
    ]
    lines = ["Calibration time vs log length (tricycle, clutter on):", table(HEADERS, rows)]
    m = res["memory"]
    lines.append(
        f"Peak memory, {m['minutes']:.0f}-min log: {m['peak_mb']:.0f} MiB maxrss of a fresh "
        f"process (imports alone {m['imports_mb']:.0f} MiB; target < {m['target_mb']:.0f})"
    )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--minutes", type=float, nargs="+", default=list(MINUTES))
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--workdir", type=Path)
    ap.add_argument("--probe", nargs=2, metavar=("LOG", "ROBOT"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.probe:
        _probe(*args.probe)
        return 0
    with tempfile.TemporaryDirectory(prefix="selfcal-bench-") as tmp:
        workdir = args.workdir or Path(tmp)
        workdir.mkdir(parents=True, exist_ok=True)
        res = run(workdir, tuple(args.minutes), args.jobs)
    save_json("speed", res)
    print(report(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
