"""Several lasers, one drive: one set of kinematic parameters and each laser's own pose and
(when bounded) clock offset, solved together.

Each laser has its own key instants, pairs and deskew (its scans, under its own parameters:
``calib.passes``); the solve stacks their costs (``calib.multicost``), each laser whitened
by its own noise. A laser is judged on its own: one with too few usable or agreeing pairs is
left out (its parameters held at the initial guess) and reported unobservable with the
reason, while the kinematics and the other lasers are still estimated.

Where two lasers see the same walls, B's scans are matched against A's at the same instants
(``calib.crossmatch``) and the relative-pose term (``calib.crosscost``) joins the solve
when enough matches pass and, after the solve, enough agree (``Settings.cross``); the
result's ``cross_laser_matching`` says whether it was used, and why not.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from itertools import combinations
from typing import Any

import numpy as np

from calib.cost import PairCost
from calib.crosscost import CrossCost
from calib.crossmatch import CrossPair, cross_matches, judge
from calib.crossreport import cross_json
from calib.details import Details, solution_fields
from calib.errors import InsufficientData
from calib.keys import KeySet, key_set
from calib.motions import LaserMotions
from calib.multicost import LasersCost
from calib.odometry import Odometry
from calib.passes import dropped, laser_motions
from calib.settings import Progress, Settings
from calib.solve import Box, Optimiser, Solution
from calib.uncertainty import Uncertainty, assess
from contract.arrays import LogData
from contract.params import hint, laser_of, laser_view
from contract.result import Result
from contract.robotfile import RobotFile


@dataclass
class _Laser:
    """One laser's key instants and matches in the current pass, and why it was left out."""

    name: str
    keys: KeySet | None = None
    motions: LaserMotions | None = None
    left_out: str = ""  # why it is not in the solve ("" = it is)


def _matched(
    log: LogData, spec: RobotFile, settings: Settings, progress: Progress | None,
    odometry: Odometry, t0: int, laser: _Laser, params: dict[str, float], same_keys: bool,
    polished_again: bool = False, keep_points: bool = False,
) -> None:
    """The laser's key instants (unless kept) and matches under parameters ``params``;
    ``polished_again``: a warm pass will polish these matches again (first_iterations)."""
    view, local = log.laser(laser.name), laser_view(params, laser.name)
    margin = float(spec.bounds.get(f"{laser.name}.time_offset", 0.0))
    previous = laser.motions if same_keys and settings.match.warm_refine else None
    if laser.keys is None or not same_keys:
        laser.keys = key_set(
            view, odometry, t0, local, settings.segment_length, settings.segment_angle,
            settings.gap_factor, margin,
        )
    ks = laser.keys
    laser.motions = laser_motions(
        view, odometry, t0, ks.keys, ks.times, local, settings, progress, ks.groups, previous,
        polished_again, keep_points,
    )
    usable = int(laser.motions.ok.sum())
    if usable < settings.min_pairs:
        laser.left_out = (
            f"only {usable} of {len(laser.motions.ok)} scan matches usable "
            f"(need {settings.min_pairs}): too few points, a blocked or narrow view? clear its "
            "view and drive the manoeuvre again, or hold its pose ([bounds] 0)"
        )


def _cross_matched(
    log: LogData, settings: Settings, progress: Progress | None, odometry: Odometry, t0: int,
    lasers: list[_Laser], cross: CrossPair, params: dict[str, float], same_keys: bool,
) -> None:
    """The cross matches of a pair of lasers under ``params`` (a pass after the first, its
    matches kept in the solve: polished again), or why the pair has none."""
    if not settings.cross_laser_matching:
        cross.left_out = "off ([calibration] cross_laser_matching = false)"
        return
    state = {laser.name: laser for laser in lasers}
    out = [n for n in (cross.a, cross.b) if state[n].left_out]
    if out:
        cross.left_out = f"laser {out[0]} is left out of the solve"
        return
    keys = state[cross.a].keys
    assert keys is not None
    warm = same_keys and settings.match.warm_refine and not cross.left_out
    motions_a = state[cross.a].motions  # matched in this pass, under ``params``
    cross.matches = cross_matches(
        log, odometry, t0, cross.a, cross.b, keys.keys, params, settings.match, settings.cross,
        settings.deskew, cross.matches if warm else None, progress,
        motions_a.key_points if motions_a is not None else None,
    )
    cross.left_out = judge(cross.matches, settings.cross)


def _cross_costs(
    crosses: list[CrossPair], odometry: Odometry, settings: Settings,
) -> list[CrossCost]:
    """The cost terms of the pairs of lasers in the solve."""
    out = []
    for cross in crosses:
        if cross.left_out or cross.matches is None:
            continue
        m = cross.matches
        out.append(CrossCost(odometry, m.a, m.b, m.times_a[m.ok], m.times_b[m.ok],
                             m.motion[m.ok], use_heading=settings.use_heading))
    return out


def _box(spec: RobotFile, lasers: list[_Laser]) -> Box:
    """The search box with every left-out laser's parameters held at the initial guess."""
    out = {laser.name for laser in lasers if laser.left_out}
    bounds = {n: (0.0 if laser_of(n) in out else v) for n, v in spec.bounds.items()}
    return Box.from_spec(spec.initial, bounds)


def _solve(
    lasers: list[_Laser], crosses: list[CrossPair], odometry: Odometry, spec: RobotFile,
    settings: Settings, progress: Progress | None, start: dict[str, float] | None,
) -> tuple[LasersCost, Solution, Box]:
    """Solve over the lasers in use and the cross terms in use; a laser whose pairs mostly
    disagree with the rest is left out, and a cross term with too few agreeing matches,
    and the solve run again without it."""
    while True:
        used = [laser for laser in lasers if not laser.left_out]
        if not used:
            raise InsufficientData(
                "no laser has enough usable scan matches: "
                + "; ".join(f"{laser.name}: {laser.left_out}" for laser in lasers)
            )
        box = _box(spec, lasers)
        parts = []
        for laser in used:
            m = laser.motions
            assert m is not None
            parts.append(PairCost(odometry, m.key_times, m.pairs[m.ok], m.motion[m.ok],
                                  use_heading=settings.use_heading))
        for cross in crosses:  # a left-out laser's cross terms leave with it
            gone = [n for n in (cross.a, cross.b) if n not in {la.name for la in used}]
            if gone and not cross.left_out:
                cross.left_out = f"laser {gone[0]} is left out of the solve"
        in_use = [cross for cross in crosses if not cross.left_out]
        cost = LasersCost(tuple(laser.name for laser in used), parts,
                          use_heading=settings.use_heading,
                          cross=_cross_costs(in_use, odometry, settings))
        x0 = None if start is None else np.array(
            [(start[n] - c) / h for n, c, h in zip(box.names, box.center, box.half, strict=True)]
        )
        solve_progress = (lambda d, t: progress("optimise", d, t)) if progress else None
        optimiser = Optimiser(cost, box, settings.solve)
        solution = optimiser.run(solve_progress, x0)
        cost = optimiser.cost  # type: ignore[assignment]  # its copy: each laser's noise
        kept = cost.split(solution.inliers)
        again = False
        for laser in used:
            k, total = int(kept[laser.name].sum()), len(kept[laser.name])
            if k < settings.min_pairs and k < 0.5 * total:
                again = True
                laser.left_out = (
                    f"only {k} of {total} scan matches agree with odometry and the other "
                    "lasers"
                )
        for cross, rows in zip(in_use, cost.cross_rows(solution.inliers), strict=True):
            cross.agreeing = int(rows.sum())
            if not again and cross.agreeing < settings.cross.min_matches:
                again = True
                cross.left_out = (
                    f"only {cross.agreeing} of {len(rows)} cross matches agree with odometry "
                    "and the lasers' pairs"
                )
        if not again:
            return cost, solution, box


def calibrate_lasers(
    log: LogData, spec: RobotFile, settings: Settings, progress: Progress | None,
    odometry: Odometry, t0: int, started: float,
) -> Result:
    """The calibration of a robot file with [lasers] (see the module's docstring)."""
    missing = [n for n in spec.lasers if n not in log.lasers]
    if missing:
        raise InsufficientData(f"the log has no scans of laser(s) {missing}")
    timing = {"match_s": 0.0, "optimise_s": 0.0}
    lasers = [_Laser(name) for name in spec.lasers]
    crosses = [CrossPair(a, b) for a, b in combinations(spec.lasers, 2)]
    p = dict(spec.initial)
    start: dict[str, float] | None = None
    evaluations = 0
    passes = 2 if settings.refine_matches and settings.deskew else 1
    # A laser whose key scans a cross pair matches against keeps their deskewed points.
    targets = {c.a for c in crosses} if settings.cross_laser_matching else set()
    for n_pass in range(passes):
        t = time.perf_counter()
        for laser in lasers:
            if n_pass == 0 or not laser.left_out:  # one left out stays out
                _matched(log, spec, settings, progress, odometry, t0, laser, p, n_pass > 0,
                         n_pass + 1 < passes and settings.match.warm_refine,
                         laser.name in targets)
        for cross in crosses:
            _cross_matched(log, settings, progress, odometry, t0, lasers, cross, p,
                           n_pass > 0)
        timing["match_s"] += time.perf_counter() - t
        t = time.perf_counter()
        cost, solution, box = _solve(lasers, crosses, odometry, spec, settings, progress,
                                     start)
        timing["optimise_s"] += time.perf_counter() - t
        evaluations += solution.evaluations
        p = box.params(solution.x)
        start = p
    unc = assess(solution, box)
    kinematic = [n for n in unc.unobservable if laser_of(n) is None]
    result = _result(log, spec, lasers, cost, solution, box, unc, timing, evaluations, started)
    noise = {f"{c.a}-{c.b}": (c.sigma_position, c.sigma_heading) for c in cost.cross}
    used = {laser.name for laser in lasers if not laser.left_out}
    result.cross_laser = cross_json(crosses, result.parameters, box, unc.covariance, used,
                                    noise)
    if kinematic:
        hints = "; ".join(f"{n}: {hint(n, spec.model)}" for n in kinematic)
        raise InsufficientData(
            f"not exciting enough: unobservable {kinematic} ({hints})", result
        )
    return result


def _breakdown(
    spec: RobotFile, lasers: list[_Laser], cost: LasersCost, solution: Solution,
    unc: Uncertainty,
) -> dict[str, dict[str, Any]]:
    """Per laser: topic, frame, pairs used and rejected, noise, observability and why."""
    kept = cost.split(solution.inliers)
    parts = dict(zip(cost.names, cost.parts, strict=True))
    out: dict[str, dict[str, Any]] = {}
    for laser in lasers:
        section = spec.lasers[laser.name]
        m = laser.motions
        assert m is not None and laser.keys is not None
        inliers = kept.get(laser.name, np.zeros(int(m.ok.sum()), dtype=bool))
        mine = [n for n in spec.estimated if laser_of(n) == laser.name]
        unobservable = mine if laser.left_out else [
            n for n in unc.unobservable if laser_of(n) == laser.name
        ]
        reason = laser.left_out or (
            "; ".join(f"{n}: {hint(n, spec.model)}" for n in unobservable)
        )
        part = parts.get(laser.name)
        out[laser.name] = {
            "topic": section.topic,
            "frame_id": section.frame_id,
            "pairs": int(inliers.sum()),
            "rejected_pairs": int(len(m.ok) - inliers.sum()),
            "dropped_pairs": dropped(m, inliers, laser.keys.across_gaps),
            "key_instants": len(laser.keys.keys),
            "used": not laser.left_out,
            "observable": not unobservable,
            "unobservable": unobservable,
            "reason": reason,
            "noise": {
                "position": part.sigma_position if part else None,
                "heading": part.sigma_heading if part else None,
            },
        }
    return out


def _result(
    log: LogData, spec: RobotFile, lasers: list[_Laser], cost: LasersCost,
    solution: Solution, box: Box, unc: Uncertainty, timing: dict[str, float],
    evaluations: int, started: float,
) -> Result:
    final = box.params(solution.x)
    inlier = replace(cost)
    masks = cost.split(solution.inliers)
    inlier.parts = [
        replace(c, pairs=c.pairs[masks[n]], laser_motion=c.laser_motion[masks[n]])
        for n, c in zip(cost.names, cost.parts, strict=True)
    ]
    inlier.cross = [
        replace(c, times_a=c.times_a[k], times_b=c.times_b[k], motion=c.motion[k])
        for c, k in zip(cost.cross, cost.cross_rows(solution.inliers), strict=True)
    ]
    breakdown = _breakdown(spec, lasers, cost, solution, unc)
    left_out = [n for laser in lasers if laser.left_out
                for n in spec.estimated if laser_of(n) == laser.name]
    unobservable = tuple(dict.fromkeys([*unc.unobservable, *left_out]))
    warnings = [*log.warnings] + [
        f"laser {name} unobservable ({', '.join(b['unobservable'])}): {b['reason']}"
        for name, b in breakdown.items() if not b["observable"]
    ]
    warnings += [f"{n} ended at the edge of its search box: widen [bounds]" for n in unc.at_edge]
    if solution.sigma2 > 4.0:
        warnings.append(f"residuals are {np.sqrt(solution.sigma2):.1f}x their noise estimate")
    details = _details(cost, solution, unc, box, spec.initial, final, inlier)
    first = next(laser for laser in lasers if laser.keys is not None)
    assert first.keys is not None
    return Result(
        robot=spec.robot_id,
        model=spec.model,
        parameters=final,
        uncertainty={n: (None if n in left_out else unc.std.get(n)) for n in final},
        initial=dict(spec.initial),
        cost_initial=inlier.position_cost(spec.initial),
        cost_final=inlier.position_cost(final),
        pairs=sum(b["pairs"] for b in breakdown.values()),
        rejected_pairs=sum(b["rejected_pairs"] for b in breakdown.values()),
        evaluations=evaluations,
        elapsed_s=time.perf_counter() - started,
        timing=timing,
        observable=not unobservable,
        warnings=warnings,
        unobservable=unobservable,
        at_edge=unc.at_edge,
        keys={
            "segment_length": first.keys.segment_length,
            "segment_angle": first.keys.segment_angle,
            "chosen_by": "fixed (several lasers)",
            "key_instants": sum(len(la.keys.keys) for la in lasers if la.keys is not None),
        },
        dropped_pairs={
            k: sum(b["dropped_pairs"][k] for b in breakdown.values())
            for k in next(iter(breakdown.values()))["dropped_pairs"]
        },
        covariance=np.asarray(unc.covariance, dtype=float).tolist(),
        lasers=breakdown,
        details=details,
    )


def _details(
    cost: LasersCost, solution: Solution, unc: Uncertainty, box: Box,
    initial: dict[str, float], final: dict[str, float], inlier: LasersCost,
) -> Details:
    """The report's arrays, the lasers' pairs one after the other (each laser's key
    instants on its own clock, its pairs indexing them)."""
    offsets = np.cumsum([0, *(len(c.key_times) for c in cost.parts)])
    return Details(
        key_times=np.concatenate([c.key_times for c in cost.parts]),
        pairs=np.vstack([c.pairs + o for c, o in zip(cost.parts, offsets, strict=False)]),
        laser_motion=cost.laser_motion,
        odometry=cost.parts[0].odometry,
        **{**solution_fields(cost, solution, unc, initial, final),
           "inliers": solution.inliers[:cost.n_pairs]},  # the cross terms' rows follow
        match_reasons=[],
        evaluated=np.array(solution.points),
        stages=list(solution.stages),
        inlier_cost=inlier,
        box=box,
    )
