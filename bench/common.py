"""Shared helpers of the benchmarks: simulated logs, calibration runs, units, tables, JSON.

Simulated logs are written at run time into a work directory (never committed) under a
name derived from their configuration, so the benchmarks of one run share them.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import platform
import subprocess
import time
import tomllib
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from agent.robotfile import RobotFile, load_robot, parse_robot
from calib.calibrate import InsufficientData, Result, Settings, calibrate
from contract.arrays import JointSamples, LogData, Scans
from contract.log import read_log
from contract.params import human_unit
from drivers.sim.manoeuvre import Spiral
from drivers.sim.scanner import ScannerModel
from drivers.sim.simulate import SimConfig, SimLog, robot_toml, simulate, write
from drivers.sim.truth import TOLERANCE, errors

BENCH = Path(__file__).resolve().parent
REPO = BENCH.parent
RESULTS = BENCH / "results"
DATA = Path(os.environ.get("SELFCAL_DATA", REPO / "tests" / "data"))  # the real logs
DEFAULT_TURNS = 1.58
CENSI = "censi_lstraight"  # the real pose-stream log with a published calibration
CENSI_PATHS = {"log": DATA / f"{CENSI}.mcap", "robot": DATA / f"{CENSI}.robot.toml"}


# ------------------------------------------------------------------ units and tables


def unit(name: str) -> tuple[float, str]:
    """Display factor and unit of a parameter (SI/rad -> mm, deg, ms)."""
    return human_unit(name)


def table(headers: Sequence[str], rows: Iterable[Sequence[Any]]) -> str:
    """A plain fixed-width text table (also valid Markdown)."""
    cells = [[str(h) for h in headers]] + [[_cell(v) for v in r] for r in rows]
    widths = [max(len(r[k]) for r in cells) for k in range(len(headers))]
    lines = [
        "| " + " | ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)) + " |" for r in cells
    ]
    lines.insert(1, "|" + "|".join("-" * (w + 2) for w in widths) + "|")
    return "\n".join(lines)


def _cell(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}" if abs(v) < 1e4 else f"{v:.3e}"
    return str(v)


def save_json(name: str, data: dict) -> Path:
    """Write bench/results/NAME.json with the run's context."""
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / f"{name}.json"
    payload = {"benchmark": name, "context": context(), **data}
    path.write_text(json.dumps(payload, indent=1, default=_json_default) + "\n", "utf-8")
    return path


def _json_default(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(type(o))


def context() -> dict:
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True, text=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no", "calib", "drivers"],
            cwd=REPO,
            capture_output=True,
            text=True,
        ).stdout.split("\n")
    except OSError:
        commit, dirty = "", []
    return {
        "engine_uncommitted": [line[3:] for line in dirty if line.strip()],
        "time": time.strftime("%Y-%m-%d %H:%M:%S"),
        "commit": commit,
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
        "machine": platform.machine(),
    }


def parallel(fn: Callable, items: Sequence, jobs: int) -> list:
    """fn over items in ``jobs`` processes (in order); jobs <= 1 runs in this process."""
    if jobs <= 1 or len(items) <= 1:
        return [fn(x) for x in items]
    with ProcessPoolExecutor(max_workers=min(jobs, len(items))) as pool:
        return list(pool.map(fn, items))


# ------------------------------------------------------------------ simulated logs


@dataclass(frozen=True)
class Case:
    """One simulated log: the simulator config and, optionally, a fixed true robot."""

    config: SimConfig
    truth: tuple[tuple[str, float], ...] | None = None  # fixed true parameters

    @property
    def name(self) -> str:
        key = repr((asdict(self.config), self.truth)).encode()
        return f"{self.config.model[:4]}-s{self.config.seed}-{hashlib.sha1(key).hexdigest()[:10]}"


def sim_config(
    model: str = "tricycle",
    seed: int = 0,
    range_sigma: float = 0.01,
    clutter: bool = False,
    time_offset: bool = False,
    turns: float = DEFAULT_TURNS,
    scanner: str = "nav350",
) -> SimConfig:
    """A simulator config; ``clutter``: one walking person and 1% outlier beams.

    ``scanner``: "nav350" (360 deg, 1440 beams, 8 Hz) or "urg04lx" (240 deg, 682 beams,
    10 Hz, 5.6 m, scans 60-140 ms apart; its time offset, when on, is a 140-180 ms lag
    as on mines_rover, searched within +-0.3 s)."""
    offset, bound = 0.0, 0.05
    outliers = 0.01 if clutter else 0.0
    if scanner == "urg04lx":
        model_ = ScannerModel.urg04lx(range_sigma=range_sigma, outlier_rate=outliers)
        if time_offset:
            offset, bound = 0.14 + 0.01 * (seed % 5), 0.3
    else:
        model_ = ScannerModel(range_sigma=range_sigma, outlier_rate=outliers)
        if time_offset:  # 15..30 ms, either sign, varying with the seed
            offset = (0.015 + 0.005 * (seed % 4)) * (1.0 if seed % 2 else -1.0)
    return SimConfig(
        model=model,
        seed=seed,
        people=1 if clutter else 0,
        time_offset=offset,
        estimate_time_offset=time_offset,
        time_offset_bound=bound,
        scanner=model_,
        spiral=Spiral(turns=turns),
    )


def simulate_case(case: Case) -> SimLog:
    """Simulate; with ``case.truth`` the true robot is that one instead of a random draw."""
    if case.truth is None:
        return simulate(case.config)
    return simulate(replace(case.config, truth=dict(case.truth)))


def ensure_log(case: Case, workdir: Path) -> dict[str, Path]:
    """The case's log files in ``workdir``, simulated and written unless already there."""
    name = case.name
    paths = {
        k: workdir / f"{name}.{ext}"
        for k, ext in (("log", "mcap"), ("robot", "robot.toml"), ("truth", "truth.json"))
    }
    if not all(p.exists() for p in paths.values()):
        sim = simulate_case(case)
        tmp = f"{name}.tmp{os.getpid()}"
        written = write(sim, workdir, tmp)
        for key, path in paths.items():
            written[key].replace(path)
        written["trajectory"].unlink(missing_ok=True)
    return paths


def ensure_logs(cases: Sequence[Case], workdir: Path, jobs: int) -> list[dict[str, Path]]:
    """Each case's log files (``ensure_log``), simulated in ``jobs`` processes."""
    return parallel(_ensure_log, [(c, workdir) for c in cases], jobs)


def _ensure_log(item: tuple[Case, Path]) -> dict[str, Path]:
    return ensure_log(*item)


def censi_published() -> tuple[dict[str, float], dict[str, float]]:
    """The censi log's published calibration and its std (from the published covariance)."""
    published = json.loads((DATA / f"{CENSI}.published.json").read_text("utf-8"))
    pub = published["published"]
    return pub, dict(zip(pub, published["published_std_from_covariance"], strict=True))


def load(paths: dict[str, Path]) -> tuple[LogData, RobotFile, dict[str, float]]:
    spec = load_robot(paths["robot"])
    log = read_log(
        paths["log"],
        joint_names=spec.joint_names(),
        joints_topic=spec.topics.joints,
        scan_topic=spec.topics.scan,
        pose_topic=spec.topics.laser_pose,
    )
    truth = json.loads(paths["truth"].read_text("utf-8"))["true"] if "truth" in paths else {}
    return log, spec, truth


# ------------------------------------------------------------------ calibration runs


def run_calibration(
    log: LogData, spec: RobotFile, truth: dict[str, float], settings: Settings | None = None
) -> dict:
    """Calibrate and compare with the truth; a record of plain values for JSON."""
    settings = settings or Settings()
    started = time.perf_counter()
    try:
        result = calibrate(log, spec, settings)
        failure = ""
    except InsufficientData as exc:
        result, failure = exc.result, str(exc)
    wall = time.perf_counter() - started
    record = describe(result, spec, truth)
    record.update(failure=failure, wall_s=wall)
    return record


def describe(result: Result | None, spec: RobotFile, truth: dict[str, float]) -> dict:
    """Plain values of a Result, with errors and interval checks against the truth."""
    names = list(spec.estimated)
    record: dict[str, Any] = {"estimated": names, "failure": ""}
    if result is None:
        return record
    sigma = {n: result.uncertainty.get(n) for n in names}
    record.update(
        parameters={n: result.parameters[n] for n in names},
        sigma=sigma,
        pairs=result.pairs,
        rejected_pairs=result.rejected_pairs,
        evaluations=result.evaluations,
        cost=[result.cost_initial, result.cost_final],
        elapsed_s=result.elapsed_s,
    )
    if truth:
        err = errors(result.parameters, truth, names)
        record["error"] = err
        record["within_2sigma"] = {
            n: bool(sigma[n] is not None and abs(e) <= 2.0 * sigma[n]) for n, e in err.items()
        }
        record["within_tolerance"] = {
            n: bool(abs(e) <= TOLERANCE.get(n, math.inf)) for n, e in err.items()
        }
    return record


def in_memory(case: Case) -> tuple[LogData, RobotFile, dict[str, float]]:
    """Simulate a case straight into LogData (as read_log would give it), no file.

    Skips writing and reading the MCAP (about 1.5 s a log; timed in bench/speed.py).
    """
    sim = simulate_case(case)
    sc = sim.config.scanner
    spec = parse_robot(tomllib.loads(robot_toml(sim, case.name)))
    scans = Scans(
        stamps_ns=sim.scan_stamps,
        # As read_log gives them: float32 message fields, the layout rounded.
        angle_min=round(float(np.float32(sc.angle_min)), 7),
        angle_increment=round(float(np.float32(sc.angle_increment)), 9),
        time_increment=float(np.float32(sc.time_increment)),
        range_min=float(np.float32(sc.range_min)),
        range_max=float(np.float32(sc.range_max)),
        ranges=sim.scan_ranges,
    )
    joints = JointSamples(sim.joint_stamps, tuple(sim.joint_names), sim.joint_positions)
    return LogData(joints, scans=scans), spec, dict(sim.true)


def calibrate_case(item: tuple[Case, Path | None, Settings | None]) -> dict:
    """Simulate (if needed), read and calibrate one case; picklable for ``parallel``.

    With no work directory the log stays in memory (``in_memory``).
    """
    case, workdir, settings = item
    log, spec, truth = in_memory(case) if workdir is None else load(ensure_log(case, workdir))
    record = run_calibration(log, spec, truth, settings)
    record["case"] = {**asdict(case.config), "name": case.name}
    record["truth"] = {n: truth[n] for n in record["estimated"] if n in truth}
    return record


def summarise(records: list[dict]) -> dict[str, dict[str, float]]:
    """Per parameter over the records with errors: mean, std, worst |error|, coverage."""
    names: list[str] = []
    for r in records:
        names += [n for n in r.get("error", {}) if n not in names]
    out = {}
    for n in names:
        rs = [r for r in records if n in r.get("error", {})]
        e = np.array([r["error"][n] for r in rs])
        out[n] = {
            "runs": len(rs),
            "mean": float(e.mean()),
            "std": float(e.std(ddof=1)) if len(e) > 1 else 0.0,
            "worst": float(np.max(np.abs(e))),
            "rms": float(np.sqrt(np.mean(e**2))),
            "coverage_2sigma": float(np.mean([r["within_2sigma"][n] for r in rs])),
            "within_tolerance": float(np.mean([r["within_tolerance"][n] for r in rs])),
            "tolerance": TOLERANCE.get(n, math.nan),
        }
    return out


def summary_rows(summary: dict[str, dict[str, float]]) -> list[list[Any]]:
    """Rows for ``table`` of a summary, in display units."""
    rows = []
    for n, s in summary.items():
        f, u = unit(n)
        rows.append(
            [
                n,
                u,
                s["runs"],
                f"{s['mean'] * f:+.4f}",
                f"{s['std'] * f:.4f}",
                f"{s['worst'] * f:.4f}",
                f"{s['tolerance'] * f:.3f}",
                f"{100 * s['within_tolerance']:.0f}%",
                f"{100 * s['coverage_2sigma']:.0f}%",
            ]
        )
    return rows


SUMMARY_HEADERS = (
    "parameter",
    "unit",
    "runs",
    "mean err",
    "std",
    "worst abs err",
    "tolerance",
    "in tol",
    "truth in 2σ",
)


def with_settings(settings: Settings | None, **changes: Any) -> Settings:
    return replace(settings or Settings(), **changes)
