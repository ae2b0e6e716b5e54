"""Issue 12's speed targets: `selfcal calibrate` end to end, this tree beside a baseline.

    python -m bench.bench_speed_targets [--minutes 2.5 7.6 20] [--repeat 3] [--baseline REV]

Each calibration is a fresh ``python -m agent.cli calibrate`` process (what a technician
waits for: start-up, imports, reading, matching, optimising, writing), timed by wall clock,
its peak memory the child's maxrss (``os.wait4``). The baseline is a commit (default: where
this branch left ``main``) exported with ``git archive`` into a temporary directory and run
the same way, its runs interleaved with this tree's so that both see the same load. Logs are
the tricycle spirals of bench/speed.py (clutter on), simulated once into ``--workdir``
(default $TMPDIR/selfcal-speed-logs). Printed: per log length, median wall, per-stage time
(the result's ``timing``), peak MiB, errors against the simulator's truth beside the
reported sigma, before and after; `selfcal --help` / `selfcal trigger --help` start-up;
the targets PASS/FAIL.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

from bench.common import REPO, ensure_log, parallel, save_json, table, unit
from bench.speed import case_for
from drivers.sim.truth import TOLERANCE

MINUTES = (2.5, 7.6, 20.0)
# log minutes -> wall-time target (s); memory target for the longest log
WALL_TARGET = {2.5: 3.0, 7.6: 8.0, 20.0: 20.0}
MEMORY_TARGET_MB = 300.0
STARTUP_TARGET_S = 0.3


def _git(*args: str) -> str:
    return subprocess.run(
        ["git", *args], cwd=REPO, capture_output=True, text=True, check=True
    ).stdout.strip()


def default_baseline() -> str:
    try:
        return _git("merge-base", "HEAD", "main")
    except subprocess.CalledProcessError:
        return _git("rev-parse", "HEAD~1")


def export(rev: str, into: Path) -> Path:
    """The tree of ``rev`` as plain files under ``into`` (no git worktree is registered)."""
    sha = _git("rev-parse", rev)
    dest = into / f"baseline-{sha[:10]}"
    if not (dest / "agent" / "cli.py").exists():
        archive = subprocess.run(
            ["git", "archive", "--format=tar", sha], cwd=REPO, capture_output=True, check=True
        ).stdout
        tmp = Path(tempfile.mkstemp(suffix=".tar")[1])
        tmp.write_bytes(archive)
        with tarfile.open(tmp) as tar:
            tar.extractall(dest, filter="data")
        tmp.unlink()
    return dest


def run_cli(tree: Path, args: list[str]) -> tuple[float, float, int, float]:
    """Wall seconds, peak MiB (maxrss of the child), exit code and CPU seconds (user +
    system, its worker processes included) of ``selfcal ARGS``."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    started = time.perf_counter()
    proc = subprocess.Popen(
        [sys.executable, "-m", "agent.cli", *args],
        cwd=tree,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - started
    proc.returncode = os.waitstatus_to_exitcode(status)
    err = proc.stderr.read().decode(errors="replace") if proc.stderr else ""
    if proc.returncode not in (0, 3):
        raise RuntimeError(f"{tree}: selfcal {' '.join(args)} failed: {err[-2000:]}")
    return wall, usage.ru_maxrss / 1024.0, proc.returncode, usage.ru_utime + usage.ru_stime


def calibrate_once(tree: Path, paths: dict[str, Path], out: Path) -> dict:
    wall, peak, code, cpu = run_cli(
        tree,
        ["calibrate", str(paths["log"]), "--robot", str(paths["robot"]), "--output", str(out),
         "--quiet"],
    )
    result = json.loads(out.read_text("utf-8"))
    truth = json.loads(paths["truth"].read_text("utf-8"))["true"]
    names = [n for n, s in result["uncertainty"].items() if s is not None and n in truth]
    return {
        "wall_s": wall,
        "cpu_s": cpu,
        "peak_mb": peak,
        "exit": code,
        "timing": result.get("timing", {}),
        "evaluations": result["evaluations"],
        "pairs": result["pairs"],
        "error": {n: result["parameters"][n] - truth[n] for n in names},
        "sigma": {n: result["uncertainty"][n] for n in names},
    }


def startup(tree: Path, repeat: int) -> dict[str, float]:
    out = {}
    for name, args in (("help", ["--help"]), ("trigger_help", ["trigger", "--help"])):
        out[name] = statistics.median(run_cli(tree, args)[0] for _ in range(max(repeat, 3)))
    return out


def median_run(runs: list[dict]) -> dict:
    """The run of median wall time, with the medians of wall and stage times."""
    runs = sorted(runs, key=lambda r: r["wall_s"])
    mid = dict(runs[len(runs) // 2])
    mid["walls"] = [r["wall_s"] for r in runs]
    stages = {k for r in runs for k in r["timing"]}
    mid["timing"] = {k: statistics.median(r["timing"].get(k, 0.0) for r in runs) for k in stages}
    mid["cpu_s"] = statistics.median(r["cpu_s"] for r in runs)
    mid["peak_mb"] = max(r["peak_mb"] for r in runs)
    return mid


def _log(minutes: float, workdir: Path) -> dict[str, Path]:
    return ensure_log(case_for(minutes), workdir)


def _ensure(item: tuple[float, Path]) -> dict[str, Path]:
    return _log(*item)


def run(minutes: tuple[float, ...], repeat: int, baseline: str, workdir: Path) -> dict:
    workdir.mkdir(parents=True, exist_ok=True)
    logs = parallel(_ensure, [(m, workdir) for m in minutes], 2)
    res: dict = {"baseline": _git("rev-parse", "--short", baseline), "runs": {}}
    with tempfile.TemporaryDirectory(prefix="selfcal-speed-") as tmp:
        trees = {"before": export(baseline, Path(tmp)), "after": REPO}
        res["startup"] = {k: startup(t, repeat) for k, t in trees.items()}
        for m, paths in zip(minutes, logs, strict=True):
            runs: dict[str, list[dict]] = {"before": [], "after": []}
            for k in range(repeat):
                for name, tree in trees.items():
                    out = Path(tmp) / f"{name}-{m}-{k}.json"
                    runs[name].append(calibrate_once(tree, paths, out))
            res["runs"][str(m)] = {name: median_run(r) for name, r in runs.items()}
            print(f"[{m} min: before {res['runs'][str(m)]['before']['wall_s']:.1f} s, after "
                  f"{res['runs'][str(m)]['after']['wall_s']:.1f} s]", file=sys.stderr, flush=True)
    res["targets"] = targets(res)
    return res


def targets(res: dict) -> list[tuple[str, bool]]:
    out = []
    for m, r in res["runs"].items():
        a = r["after"]
        goal = WALL_TARGET.get(float(m))
        if goal is not None:
            out.append((f"{m} min wall {a['wall_s']:.2f} s <= {goal:.0f} s", a["wall_s"] <= goal))
        if float(m) >= 20.0:
            out.append((f"{m} min peak {a['peak_mb']:.0f} MiB < {MEMORY_TARGET_MB:.0f}",
                        a["peak_mb"] < MEMORY_TARGET_MB))
        tol = all(abs(e) <= TOLERANCE[n] for n, e in a["error"].items())
        out.append((f"{m} min: every error within tolerance", tol))
    for name, t in res["startup"]["after"].items():
        out.append((f"selfcal {name.replace('_', ' ')} {t:.2f} s < {STARTUP_TARGET_S}",
                    t < STARTUP_TARGET_S))
    # linear in the log's length: seconds per log minute of the longest within 1.5x of the
    # shortest's, start-up (the --help time) taken out
    mins = sorted(res["runs"], key=float)
    if len(mins) > 1:
        base = res["startup"]["after"]["help"]
        rate = [(res["runs"][m]["after"]["wall_s"] - base) / float(m) for m in (mins[0], mins[-1])]
        out.append((f"cost linear: {rate[0]:.2f} -> {rate[1]:.2f} s per log minute (<= 1.5x)",
                    rate[1] <= 1.5 * rate[0]))
    return out


STAGES = ("read_s", "match_s", "optimise_s")


def report(res: dict) -> str:
    rows = []
    for m, r in res["runs"].items():
        for name in ("before", "after"):
            x = r[name]
            rows.append(
                [m, name, f"{x['wall_s']:.2f}", f"{x['cpu_s']:.2f}",
                 *(f"{x['timing'].get(s, 0.0):.2f}" for s in STAGES),
                 f"{x['peak_mb']:.0f}", x["evaluations"], x["pairs"]]
            )
    load = os.getloadavg()
    lines = [
        f"load average at the end {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} on "
        f"{os.cpu_count()} cores (CPU s: user + system of the process and its workers)",
        f"`selfcal calibrate`, fresh process, median of {len(r['before']['walls'])} "
        f"(before = {res['baseline']}, after = this tree):",
        table(("log min", "tree", "wall s", "CPU s", "read s", "match s", "optimise s", "peak MiB",
               "evals", "pairs"), rows),
    ]
    acc = []
    for m, r in res["runs"].items():
        b, a = r["before"], r["after"]
        for n in a["error"]:
            f, u = unit(n)
            acc.append([m, n, u, f"{b['error'].get(n, float('nan')) * f:+.4f}",
                        f"{a['error'][n] * f:+.4f}", f"{(b['sigma'].get(n) or 0) * f:.4f}",
                        f"{a['sigma'][n] * f:.4f}", f"{TOLERANCE[n] * f:.3f}"])
    lines += ["Errors against truth and the reported 1-sigma, before / after:",
              table(("log min", "parameter", "unit", "err before", "err after", "σ before",
                     "σ after", "tolerance"), acc)]
    s = res["startup"]
    lines.append(
        f"start-up: `selfcal --help` {s['before']['help']:.2f} -> {s['after']['help']:.2f} s, "
        f"`selfcal trigger --help` {s['before']['trigger_help']:.2f} -> "
        f"{s['after']['trigger_help']:.2f} s"
    )
    lines.append("Targets:")
    lines += [f"  {'PASS' if ok else 'FAIL'}  {text}" for text, ok in res["targets"]]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--minutes", type=float, nargs="+", default=list(MINUTES))
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--baseline", help="commit to compare with (default: merge-base with main)")
    logs = Path(tempfile.gettempdir()) / "selfcal-speed-logs"
    ap.add_argument("--workdir", type=Path, default=logs, help="simulated logs (kept)")
    args = ap.parse_args(argv)
    res = run(tuple(args.minutes), args.repeat, args.baseline or default_baseline(), args.workdir)
    save_json("speed_targets", res)
    print(report(res))
    return 0 if all(ok for _, ok in res["targets"]) else 1


if __name__ == "__main__":
    sys.exit(main())
