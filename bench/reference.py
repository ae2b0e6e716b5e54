"""The reference's formulation beside selfcal's default, on the same simulated log.

    python -m bench.reference [--evaluations 10] [--seed 1]

Reference (Sousa et al., docs/method.md): pairs start -> j, scans not deskewed, EVERY cost
evaluation re-runs ICP on every pair with the guess from the current parameters,
position-only cost, NLopt DIRECT. Both sides use the same KISS-ICP matcher and key
instants, so only the formulation differs. The published budget is 200 evaluations (about
3.9 s each here); by default it runs fewer, and the time for 200 is extrapolated from the
measured per-evaluation time (labelled as such). Its accuracy is what DIRECT reached
within the evaluations actually run.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import tempfile
import time
from collections.abc import Mapping
from pathlib import Path

import nlopt
import numpy as np

from bench.common import (
    Case,
    describe,
    ensure_log,
    load,
    save_json,
    sim_config,
    table,
    unit,
)
from bench.stages import timed_calibration
from calib.keys import seconds as _seconds
from calib.matching import MatchSettings, PairMatcher, scan_points
from calib.models import get_model
from calib.motions import laser_of_robot
from calib.odometry import Odometry
from calib.pairs import key_instants, make_pairs
from calib.solve import Box
from contract.arrays import LogData
from contract.params import joint_clock, laser_pose
from contract.robotfile import RobotFile
from contract.se2 import conjugate, relative
from drivers.sim.truth import errors

PUBLISHED_EVALUATIONS = 200


class ReferenceCost:
    """Position-only cost that re-matches every start -> j pair at every evaluation."""

    def __init__(self, log: LogData, spec: RobotFile, segment_length: float = 0.5) -> None:
        joints, scans = log.joints, log.scans
        if scans is None:
            raise ValueError("the reference formulation needs scans")
        t0 = int(joints.stamps_ns[0])
        times = _seconds(joints.stamps_ns, t0)
        self.odometry = Odometry(get_model(spec.model), times, joints.positions)
        # Key instants exactly as selfcal picks them (mid-scan times, initial parameters).
        n_beams = scans.ranges.shape[1]
        candidates = _seconds(scans.stamps_ns, t0) + 0.5 * (n_beams - 1) * scans.time_increment
        inside = (candidates >= self.odometry.times[0]) & (candidates <= self.odometry.times[-1])
        idx = np.flatnonzero(inside)
        dist, rot = self.odometry.travel(spec.initial)
        t = candidates[idx]
        keys = idx[
            key_instants(
                np.interp(t, self.odometry.times, dist),
                np.interp(t, self.odometry.times, rot),
                segment_length,
                0.5,
            )
        ]
        self.key_times = candidates[keys]
        self.pairs = make_pairs(len(keys), "first")
        self.points = [scan_points(scans.ranges[k], scans.angles) for k in keys]  # no deskew
        self.matcher = PairMatcher(MatchSettings())
        self.failed_matches = 0

    def __call__(self, params: Mapping[str, float]) -> float:
        robot = self.odometry.poses_at(joint_clock(self.key_times, params), params)
        x = np.array(laser_pose(params))
        odo = relative(robot[self.pairs[:, 0]], robot[self.pairs[:, 1]])
        laser = np.empty_like(odo)
        self.failed_matches = 0
        for n, (i, j) in enumerate(self.pairs):
            m = self.matcher.match(self.points[i], self.points[j], laser_of_robot(x, odo[n]))
            laser[n] = m.pose
            self.failed_matches += not m.ok
        err = odo - conjugate(x, laser)
        return float(np.sum(err[:, :2] ** 2))


def run_reference(log: LogData, spec: RobotFile, evaluations: int) -> dict:
    """NLopt DIRECT over the box with the reference cost; per-evaluation times."""
    cost = ReferenceCost(log, spec)
    box = Box.from_spec(spec.initial, spec.bounds)
    times: list[float] = []
    best = {"value": np.inf, "x": np.zeros(len(box.names)), "failed": 0}

    def objective(x: np.ndarray, grad: np.ndarray) -> float:
        started = time.perf_counter()
        value = cost(box.params(x))
        times.append(time.perf_counter() - started)
        if value < best["value"]:
            best.update(value=value, x=np.array(x), failed=cost.failed_matches)
        return value

    n = len(box.names)
    opt = nlopt.opt(nlopt.GN_DIRECT, n)
    opt.set_lower_bounds(-np.ones(n))
    opt.set_upper_bounds(np.ones(n))
    opt.set_min_objective(objective)
    opt.set_maxeval(evaluations)
    started = time.perf_counter()
    with contextlib.suppress(nlopt.RoundoffLimited):
        opt.optimize(np.zeros(n))
    wall = time.perf_counter() - started
    per_eval = float(np.mean(times))
    return {
        "evaluations": len(times),
        "wall_s": wall,
        "per_evaluation_s": per_eval,
        "extrapolated_published_s": per_eval * PUBLISHED_EVALUATIONS,
        "pairs": len(cost.pairs),
        "failed_matches_at_best": best["failed"],
        "cost_initial": cost(spec.initial),
        "cost_final": best["value"],
        "parameters": box.params(best["x"]),
    }


def compare(workdir: Path, evaluations: int, seed: int = 1) -> dict:
    """Both formulations on one tricycle log; accuracy against the simulator's truth."""
    paths = ensure_log(Case(sim_config("tricycle", seed)), workdir)
    kept: list = []
    stages = timed_calibration(paths["log"], paths["robot"], keep=kept)
    spec, result = kept
    truth = json.loads(paths["truth"].read_text("utf-8"))["true"]
    names = list(spec.estimated)
    ours = {**describe(result, spec, truth), "wall_s": stages["total_s"]}
    log, _, _ = load(paths)
    ref = run_reference(log, spec, evaluations)
    ref["error"] = errors(ref["parameters"], truth, names)
    ref["parameters"] = {n: ref["parameters"][n] for n in names}
    return {
        "log": paths["log"].name,
        "seed": seed,
        "selfcal": {**ours, "stages": stages},
        "reference": ref,
        "per_evaluation_ratio": ref["per_evaluation_s"] / stages["per_evaluation_s"],
        "wall_ratio_published": ref["extrapolated_published_s"] / ours["wall_s"],
    }


def report(res: dict) -> str:
    ours, ref = res["selfcal"], res["reference"]
    st = ours["stages"]
    lines = [
        f"Reference formulation vs selfcal on {res['log']} (tricycle, seed {res['seed']}):",
        f"  reference: {ref['evaluations']} DIRECT evaluations in {ref['wall_s']:.1f} s, "
        f"{ref['per_evaluation_s']:.3f} s/evaluation ({ref['pairs']} pairs re-matched each)"
        + (
            f"; {PUBLISHED_EVALUATIONS} evaluations -> {ref['extrapolated_published_s']:.0f} s "
            "(extrapolated)"
            if ref["evaluations"] < PUBLISHED_EVALUATIONS
            else ""
        ),
        f"  selfcal:   {ours['wall_s']:.2f} s total incl. reading ({st['match_s']:.2f} s for "
        f"{st['matches']} matches, "
        f"{st['evaluations']} evaluations in {st['optimise_s']:.2f} s, "
        f"{st['per_evaluation_s'] * 1e6:.0f} us/evaluation)",
        f"  per-evaluation ratio: {res['per_evaluation_ratio']:.0f}x; "
        f"wall-time ratio at the published budget: {res['wall_ratio_published']:.0f}x",
    ]
    rows = []
    for n, e in ours["error"].items():
        f, u = unit(n)
        rows.append([n, u, f"{e * f:+.4f}", f"{ref['error'][n] * f:+.4f}"])
    heads = ("parameter", "unit", "selfcal error", f"reference error ({ref['evaluations']} ev.)")
    return "\n".join([*lines, table(heads, rows)])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--evaluations", type=int, default=10, help="reference DIRECT evaluations")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--workdir", type=Path)
    ap.add_argument("--name", default="reference", help="results file bench/results/NAME.json")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="selfcal-bench-") as tmp:
        workdir = args.workdir or Path(tmp)
        workdir.mkdir(parents=True, exist_ok=True)
        res = compare(workdir, args.evaluations, args.seed)
    save_json(args.name, res)
    print(report(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
