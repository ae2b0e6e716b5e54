"""The calibration pipeline: log arrays -> key instants -> laser motions -> solve -> Result.

A short pipeline over single-job modules: ``calib.keys`` (key instants), ``calib.passes``
(the laser's motions and the solve of one pass; what was dropped), ``calib.spacing`` (the
refining pass's key spacing, from the data), ``calib.advice`` (the words for people). The
result is the contract's ``Result`` (``contract.result``), its JSON what other tools read.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from calib.advice import disagree, guess_hints, warnings
from calib.cost import PairCost
from calib.details import Details, solution_fields
from calib.errors import InsufficientData
from calib.keys import KeySet, key_set, seconds
from calib.lasers import calibrate_lasers
from calib.models import get_model
from calib.motions import LaserMotions
from calib.odometry import Odometry
from calib.pairs import make_pairs, spread
from calib.passes import dropped, laser_motions, solve_pairs
from calib.settings import Progress, Settings, settings_from_spec, settings_from_table
from calib.solve import Box, Solution
from calib.spacing import choose_spacing
from calib.uncertainty import Uncertainty, assess
from contract.arrays import LogData
from contract.params import hint
from contract.result import Result
from contract.robotfile import RobotFile

__all__ = [
    "Details",
    "InsufficientData",
    "Progress",
    "Result",
    "Settings",
    "calibrate",
    "key_set",
    "laser_motions",
    "settings_from_spec",
    "settings_from_table",
]


class _Passes:
    """The passes of one calibration: their timing by stage, evaluations and search points."""

    def __init__(
        self, log: LogData, spec: RobotFile, settings: Settings, progress: Progress | None,
        odometry: Odometry, t0: int, box: Box,
    ) -> None:
        self.log, self.spec, self.settings, self.progress = log, spec, settings, progress
        self.odometry, self.t0, self.box = odometry, t0, box
        self.timing = {"match_s": 0.0, "optimise_s": 0.0}
        self.evaluations = 0
        self.points: list[np.ndarray] = []
        self.stages: list[tuple[str, int]] = []

    def timed(self, stage: str, fn: Any, *args: Any) -> Any:
        t = time.perf_counter()
        out = fn(*args)
        self.timing[stage] += time.perf_counter() - t
        return out

    def run(
        self,
        ks: KeySet,
        params: dict[str, float],
        start: np.ndarray | None,
        previous: LaserMotions | None = None,
        polished_again: bool = False,
        pairs: np.ndarray | None = None,
    ) -> tuple[LaserMotions, PairCost, Solution]:
        """Match the pairs of ``ks`` (deskewed with ``params``; ``pairs``: only these) and
        solve; refuse a pass whose matches mostly disagree with odometry.
        ``polished_again``: a warm refining pass follows (calib.motions.FIRST)."""
        settings, box = self.settings, self.box
        motions = self.timed(
            "match_s", laser_motions, self.log, self.odometry, self.t0, ks.keys, ks.times,
            params, settings, self.progress, ks.groups, previous, polished_again, False, pairs,
        )
        cost, solution = self.timed(
            "optimise_s", solve_pairs, motions, self.odometry, box, settings, self.progress,
            start,
        )
        n_pass = len({name.split(":")[0] for name, _ in self.stages})
        self.stages.extend(
            (f"pass {n_pass + 1}: {name}", self.evaluations + i) for name, i in solution.stages
        )
        self.points.extend(solution.points)
        self.evaluations += solution.evaluations
        kept = int(solution.inliers.sum())
        total = len(solution.inliers)
        if kept <= len(box.names) or (kept < settings.min_pairs and kept < 0.5 * total):
            raise InsufficientData(
                f"{'none' if kept == 0 else f'only {kept}'} of {total} "
                "scan matches agree with odometry "
                f"(need {settings.min_pairs}), even at the best point of the search box: "
                "the initial values or the bounds are probably wrong"
                + guess_hints(cost, box, solution.x, self.spec.initial)
            )
        return motions, cost, solution


# A thinned first pass matches runs of this many consecutive pairs (calib.pairs.spread).
FIRST_PASS_RUN = 5


def _odometry(log: LogData, spec: RobotFile, settings: Settings) -> tuple[Odometry, int, Box]:
    """The odometry of the joints, its time origin, and the search box; refuses a log
    that barely moves or a box with nothing to estimate."""
    joints = log.joints
    if len(joints.stamps_ns) < 3:
        raise InsufficientData("too few joint samples to integrate odometry")
    t0 = int(joints.stamps_ns[0])
    odometry = Odometry(get_model(spec.model), seconds(joints.stamps_ns, t0), joints.positions)
    dist, rot = odometry.travel(spec.initial)
    if dist[-1] < 2 * settings.segment_length and rot[-1] < 2 * settings.segment_angle:
        raise InsufficientData(
            f"the robot barely moved ({dist[-1]:.2f} m, {np.degrees(rot[-1]):.0f} deg): "
            "drive the calibration manoeuvre (a spiral inwards, then outwards the other way)"
        )
    box = Box.from_spec(spec.initial, spec.bounds)
    if not box.names:
        raise InsufficientData("no parameter has a non-zero bound: nothing to estimate")
    return odometry, t0, box


def calibrate(
    log: LogData,
    spec: RobotFile,
    settings: Settings | None = None,
    progress: Progress | None = None,
) -> Result:
    """Estimate the odometry parameters and laser extrinsics of ``spec`` from ``log``."""
    settings = settings or Settings()
    started = time.perf_counter()
    odometry, t0, box = _odometry(log, spec, settings)
    if spec.lasers:  # several lasers: their own pipeline over one set of kinematics
        return calibrate_lasers(log, spec, settings, progress, odometry, t0, started)
    passes = _Passes(log, spec, settings, progress, odometry, t0, box)
    margin = float(spec.bounds.get("time_offset", 0.0))
    ks = key_set(
        log, odometry, t0, spec.initial, settings.segment_length, settings.segment_angle,
        settings.gap_factor, margin,
    )
    # Pass 1 deskews with the initial guess and runs DIRECT; pass 2 (scans only) deskews
    # and matches again with pass 1's solution and polishes from there, at the key spacing
    # chosen from pass 1's data (calib/spacing.py).
    refine = settings.refine_matches and log.scans is not None and settings.deskew
    keys_info: dict[str, Any] = {
        "chosen_by": "fixed" if settings.key_selection == "fixed" else "default"
    }
    every = make_pairs(len(ks.keys), settings.pairing, ks.groups)
    first_pairs = (
        every[spread(len(every), settings.first_pass_pairs, FIRST_PASS_RUN)] if refine else every
    )
    motions, cost, solution = passes.run(
        ks, dict(spec.initial), None, None, refine and settings.match.warm_refine, first_pairs
    )
    if refine:
        first_ks, first_motions, first_solution = ks, motions, solution
        if settings.key_selection == "information":
            # The pilot is scan matching: its time counts in match_s (and in keys).
            chosen_at = time.perf_counter()
            ks, keys_info = passes.timed(
                "match_s", choose_spacing, log, odometry, t0, box, settings, ks, motions,
                cost, solution, margin,
            )
            keys_info["elapsed_s"] = time.perf_counter() - chosen_at
        # The same key instants: re-polish pass 1's matches (warm start); new ones: match.
        same = np.array_equal(first_ks.keys, ks.keys)
        warm = first_motions if settings.match.warm_refine else None
        deskewed_with = box.params(solution.x)
        motions, cost, solution = passes.run(
            ks, deskewed_with, solution.x, warm if same else None
        )
    unc = assess(solution, box)
    if refine and not same and keys_info["chosen_by"] == "information":
        # A first pass over some of its pairs: its sigma as all of them would give.
        ratio = sigma_ratio(assess(first_solution, box), unc, box.names) / math.sqrt(
            len(first_pairs) / len(every)
        )
        keys_info["sigma_ratio_to_first_pass"] = ratio
        if ratio >= 1.0:  # the shorter spacing did not deliver: refine at the first's
            shorter, ks = ks.segment_length, first_ks
            keys_info["chosen_by"] = (
                f"default: {shorter:g} m gave no smaller sigma than the first pass's "
                f"{ks.segment_length:g} m (x{ratio:.2f})"
            )
            motions, cost, solution = passes.run(ks, deskewed_with, first_solution.x, warm)
            unc = assess(solution, box)
    if len(first_pairs) < len(every):
        keys_info["first_pass_pairs"] = len(first_pairs)
    result = _result(log, spec, passes, ks, keys_info, motions, cost, solution, unc, started)
    if disagree(cost, solution) and unc.at_edge:
        raise InsufficientData(
            f"the solution sits at the edge of the search box ({', '.join(unc.at_edge)}) "
            "and odometry still disagrees with scan matching by "
            f"{solution.sigma_position * 1e3:.0f} mm and "
            f"{math.degrees(solution.sigma_heading):.2f} deg "
            "per pair: the initial guess or the bounds are probably wrong"
            + guess_hints(cost, box, solution.x, spec.initial),
            result,
        )
    if not unc.observable:
        hints = "; ".join(f"{n}: {hint(n, spec.model)}" for n in unc.unobservable)
        raise InsufficientData(
            f"not exciting enough: unobservable {list(unc.unobservable)} ({hints})", result
        )
    return result


def sigma_ratio(before: Uncertainty, after: Uncertainty, names: Sequence[str]) -> float:
    """The geometric mean over the parameters ``names`` of after's sigma / before's: below
    1, ``after`` pins the parameters down better."""
    a, b = before.std, after.std
    logs = [math.log(b[n] / a[n]) for n in names
            if 0.0 < a[n] < math.inf and 0.0 < b[n] < math.inf]
    return float(math.exp(sum(logs) / len(logs))) if logs else 1.0


def _result(
    log: LogData,
    spec: RobotFile,
    passes: _Passes,
    ks: KeySet,
    keys_info: dict[str, Any],
    motions: LaserMotions,
    cost: PairCost,
    solution: Solution,
    unc: Uncertainty,
    started: float,
) -> Result:
    """The last pass's solution as a Result, its arrays in ``details``."""
    box = passes.box
    final = box.params(solution.x)
    inlier_cost = PairCost(
        passes.odometry,
        motions.key_times,
        cost.pairs[solution.inliers],
        cost.laser_motion[solution.inliers],
    )
    result = Result(
        robot=spec.robot_id,
        model=spec.model,
        parameters=final,
        uncertainty={n: unc.std.get(n) for n in final},
        initial=dict(spec.initial),
        cost_initial=inlier_cost.position_cost(spec.initial),
        cost_final=inlier_cost.position_cost(final),
        pairs=int(solution.inliers.sum()),
        rejected_pairs=int(len(motions.ok) - solution.inliers.sum()),
        evaluations=passes.evaluations,
        elapsed_s=time.perf_counter() - started,
        timing=passes.timing,
        observable=unc.observable,
        warnings=[*log.warnings, *warnings(unc, solution, len(motions.ok))],
        unobservable=unc.unobservable,
        at_edge=unc.at_edge,
        keys={
            "segment_length": ks.segment_length,
            "segment_angle": ks.segment_angle,
            **keys_info,
            "key_instants": len(ks.keys),
            "log_segments": int(len(np.unique(ks.groups))),
        },
        dropped_pairs=dropped(motions, solution.inliers, ks.across_gaps),
        covariance=np.asarray(unc.covariance, dtype=float).tolist(),
    )
    # The whole optimisation, for the report's cost plot in the summary's units.
    result.details = replace(
        _details(cost, solution, unc, motions, spec.initial, final),
        evaluated=np.array(passes.points),
        stages=passes.stages,
        inlier_cost=inlier_cost,
        box=box,
        solution=solution,
    )
    return result


def _details(
    cost: PairCost, solution: Solution, unc: Uncertainty, motions: LaserMotions,
    initial: dict[str, float], final: dict[str, float],
) -> Details:
    """Arrays a report plots: trajectories, per-pair errors, the cost history."""
    return Details(
        key_times=motions.key_times,
        pairs=cost.pairs,
        laser_motion=cost.laser_motion,
        odometry=cost.odometry,
        **solution_fields(cost, solution, unc, initial, final),
        match_reasons=list(motions.reasons),
    )
