"""The calibration pipeline: log arrays -> key instants -> laser motions -> solve -> Result."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from calib.cost import PairCost
from calib.matching import MatchSettings
from calib.models import get_model
from calib.motions import LaserMotions, pose_stream_motions, scan_motions
from calib.odometry import Odometry
from calib.pairs import key_instants, make_pairs, split_at_gaps
from calib.solve import Box, Optimiser, Solution, SolveSettings, chi2_quantile
from calib.uncertainty import EDGE, Uncertainty, assess
from contract.arrays import LogData
from contract.params import hint, is_angle, joint_clock
from contract.robotfile import RobotSpec, calibration_overrides
from contract.sections import CalibrationOptions

Progress = Callable[[str, int, int], None]
OPTIONS = CalibrationOptions()


@dataclass(frozen=True)
class Settings:
    """Engine settings; the defaults are the ones measured best (see bench/)."""

    # The [calibration] options, their defaults written once (contract.sections).
    segment_length: float = OPTIONS.segment_length  # m of travel between key instants
    segment_angle: float = OPTIONS.segment_angle  # rad of rotation between key instants
    pairing: str = OPTIONS.pairing
    use_heading: bool = OPTIONS.use_heading
    deskew: bool = OPTIONS.deskew
    refine_matches: bool = OPTIONS.refine_matches  # deskew + match again with the first solution
    min_pairs: int = 10
    # "information": the refining pass's key spacing is chosen from the data among
    # calib.spacing.CANDIDATES (segment_length is the first pass's and the default);
    # "fixed": segment_length / segment_angle as given (set when a robot file gives them).
    key_selection: str = "information"
    gap_factor: float = 5.0  # a stream interval > this x its median period is a gap
    match: MatchSettings = field(default_factory=MatchSettings)
    solve: SolveSettings = field(default_factory=SolveSettings)


def settings_from_table(table: dict, base: Settings | None = None) -> Settings:
    """Settings from a ``[calibration]`` table (or command-line overrides in its keys),
    checked by the robot file's model; RobotFileError names the key."""
    return _fixed_if_given(replace(base or Settings(), **calibration_overrides(table)), table)


def settings_from_spec(spec: RobotSpec, base: Settings | None = None) -> Settings:
    """Settings with a loaded robot file's validated ``[calibration]`` overrides."""
    return _fixed_if_given(replace(base or Settings(), **spec.calibration), spec.calibration)


def _fixed_if_given(settings: Settings, table: dict) -> Settings:
    """A key spacing given explicitly is used as given."""
    if "segment_length" in table or "segment_angle" in table:
        return replace(settings, key_selection="fixed")
    return settings


class InsufficientData(Exception):
    """The log cannot calibrate: too short, no motion, or parameters unobservable."""

    def __init__(self, message: str, result: Result | None = None) -> None:
        super().__init__(message)
        self.result = result


@dataclass
class Details:
    """What a report plots and the result JSON summarises (arrays; not serialised whole)."""

    key_times: np.ndarray  # laser clock, s
    pairs: np.ndarray  # (P, 2) key indices
    laser_motion: np.ndarray  # (P, 3) matched laser motions
    odometry: Odometry
    errors_before: np.ndarray  # (P, 3) at the initial values
    errors_after: np.ndarray  # (P, 3) at the solution
    inliers: np.ndarray  # (P,) bool
    history: np.ndarray  # best cost so far per evaluation
    singular_values: np.ndarray  # relative, largest first
    estimated: tuple[str, ...]
    sigma_position: float  # m, the pair noise the cost was whitened by
    sigma_heading: float  # rad
    match_reasons: list[str]
    evaluated: np.ndarray | None = None  # every evaluated point (scaled), both passes
    stages: list[tuple[str, int]] = field(default_factory=list)  # (stage, first evaluation)
    inlier_cost: PairCost | None = None  # the summary's cost: final inlier pairs
    box: Box | None = None


@dataclass
class Result:
    robot: str
    model: str
    parameters: dict[str, float]
    uncertainty: dict[str, float | None]
    initial: dict[str, float]
    cost_initial: float
    cost_final: float
    pairs: int
    rejected_pairs: int
    evaluations: int
    elapsed_s: float
    observable: bool
    warnings: list[str]
    unobservable: tuple[str, ...] = ()
    at_edge: tuple[str, ...] = ()  # parameters that ended at their search box's edge
    timing: dict[str, float] = field(default_factory=dict)  # seconds per stage
    keys: dict = field(default_factory=dict)  # the key spacing used and how it was chosen
    dropped_pairs: dict[str, int] = field(default_factory=dict)  # pairs not used, by reason
    covariance: list[list[float]] = field(default_factory=list)  # of the estimated, SI
    details: Details | None = None  # arrays for plots, not serialised

    def with_reading(self, read_s: float, elapsed_s: float) -> Result:
        """The same result timed as its user waited for it: log reading first, then the
        whole run (``elapsed_s`` from before the log was read)."""
        return replace(self, timing={"read_s": read_s, **self.timing}, elapsed_s=elapsed_s)

    def to_json(self) -> dict:
        d = self.details
        return {
            "robot": self.robot,
            "model": self.model,
            "parameters": self.parameters,
            "uncertainty": self.uncertainty,
            "initial": self.initial,
            "cost": {"initial": self.cost_initial, "final": self.cost_final},
            "pairs": self.pairs,
            "rejected_pairs": self.rejected_pairs,
            "evaluations": self.evaluations,
            "elapsed_s": self.elapsed_s,
            "timing": self.timing,
            "observable": self.observable,
            "unobservable": list(self.unobservable),
            "at_edge": list(self.at_edge),
            "warnings": self.warnings,
            "keys": self.keys,
            "dropped_pairs": self.dropped_pairs,
            "covariance": {"estimated": list(d.estimated) if d else [], "matrix": self.covariance},
            "observability": {
                "singular_values": [float(v) for v in d.singular_values] if d else [],
                "estimated": list(d.estimated) if d else [],
            },
            "noise": {
                "position": d.sigma_position if d else None,
                "heading": d.sigma_heading if d else None,
            },
        }


def _seconds(stamps_ns: np.ndarray, t0: int) -> np.ndarray:
    return (stamps_ns - t0).astype(np.float64) * 1e-9


def _candidates(log: LogData, t0: int) -> np.ndarray:
    """Laser-clock times (s) of every scan's middle beam, or of every laser pose."""
    if log.scans is not None:
        n_beams = log.scans.ranges.shape[1]
        mid = 0.5 * (n_beams - 1) * log.scans.time_increment
        return _seconds(log.scans.stamps_ns, t0) + mid
    if log.poses is not None:
        return _seconds(log.poses.stamps_ns, t0)
    raise InsufficientData("the log has neither scans nor laser poses")


@dataclass(frozen=True)
class KeySet:
    """Key instants: scan/pose indices, laser-clock times (s), the log segment of each
    (segments are split at gaps; no pair spans two), and the consecutive pairs that a gap
    suppressed."""

    keys: np.ndarray
    times: np.ndarray
    groups: np.ndarray
    across_gaps: int
    segment_length: float
    segment_angle: float


def key_set(
    log: LogData,
    odometry: Odometry,
    t0: int,
    p: dict[str, float],
    segment_length: float,
    segment_angle: float,
    gap_factor: float = 5.0,
    margin: float = 0.0,
) -> KeySet:
    """Key instants every ``segment_length`` m or ``segment_angle`` rad within each gap-free
    segment of the log. A scan whose joint-clock time lies within ``margin`` s (the time
    offset's search half-width) of a joint segment's ends, or in a gap, is no candidate:
    its odometry would be interpolated across the gap."""
    candidates = _candidates(log, t0)
    t_joint = joint_clock(candidates, p)
    times = odometry.times
    joint_seg = split_at_gaps(times, gap_factor)
    scan_seg = split_at_gaps(candidates, gap_factor)
    numbers = np.arange(joint_seg[-1] + 1)
    starts = times[np.searchsorted(joint_seg, numbers, side="left")]
    ends = times[np.searchsorted(joint_seg, numbers, side="right") - 1]
    k = np.clip(np.searchsorted(times, t_joint, side="right") - 1, 0, len(times) - 1)
    seg = joint_seg[k]
    inside = (t_joint - margin >= starts[seg]) & (t_joint + margin <= ends[seg])
    idx = np.flatnonzero(inside)
    if len(idx) < 2:
        raise InsufficientData("scans/poses and joint states do not overlap in time")
    group = (seg * (scan_seg[-1] + 1) + scan_seg)[idx]  # non-decreasing
    dist, rot = odometry.travel(p)
    travel = np.interp(t_joint[idx], times, dist)
    rotation = np.interp(t_joint[idx], times, rot)
    keys, groups = [], []
    for g in np.unique(group):
        sel = np.flatnonzero(group == g)
        chosen = sel[key_instants(travel[sel], rotation[sel], segment_length, segment_angle)]
        keys.append(idx[chosen])
        groups.append(np.full(len(chosen), g))
    keys_a, groups_a = np.concatenate(keys), np.concatenate(groups)
    return KeySet(
        keys_a,
        candidates[keys_a],
        groups_a,
        int(np.count_nonzero(np.diff(groups_a))),
        segment_length,
        segment_angle,
    )


def laser_motions(
    log: LogData,
    odometry: Odometry,
    t0: int,
    keys: np.ndarray,
    key_times: np.ndarray,
    p: dict[str, float],
    settings: Settings,
    progress: Progress | None = None,
    groups: np.ndarray | None = None,
    previous: LaserMotions | None = None,
) -> LaserMotions:
    """The laser's motion for each pair of key instants (scans deskewed with p); with
    ``groups`` (the log segment of each key), no pair spans two segments; with
    ``previous`` (the same pairs' earlier matches), each pair is polished again from it."""
    pairs = make_pairs(len(keys), settings.pairing, groups)
    if log.scans is not None:
        return scan_motions(
            log.scans,
            keys,
            key_times,
            pairs,
            odometry,
            t0,
            p,
            settings.match,
            settings.deskew,
            progress,
            previous,
        )
    if log.poses is None:
        raise InsufficientData("the log has neither scans nor laser poses")
    return pose_stream_motions(log.poses, keys, key_times, pairs)


def _solve(
    motions: LaserMotions,
    odometry: Odometry,
    box: Box,
    settings: Settings,
    progress: Progress | None,
    start: np.ndarray | None = None,
) -> tuple[PairCost, Solution]:
    good = motions.ok
    if int(good.sum()) < settings.min_pairs:
        raise InsufficientData(
            f"only {int(good.sum())} usable pairs (need {settings.min_pairs}); "
            f"{len(good) - int(good.sum())} scan matches were rejected: drive longer"
        )
    cost = PairCost(
        odometry,
        motions.key_times,
        motions.pairs[good],
        motions.motion[good],
        use_heading=settings.use_heading,
    )
    solve_progress = (lambda done, total: progress("optimise", done, total)) if progress else None
    return cost, Optimiser(cost, box, settings.solve).run(solve_progress, start)


def calibrate(
    log: LogData,
    spec: RobotSpec,
    settings: Settings | None = None,
    progress: Progress | None = None,
) -> Result:
    """Estimate the odometry parameters and laser extrinsics of ``spec`` from ``log``."""
    settings = settings or Settings()
    started = time.perf_counter()
    warnings = list(log.warnings)
    model = get_model(spec.model)
    joints = log.joints
    if len(joints.stamps_ns) < 3:
        raise InsufficientData("too few joint samples to integrate odometry")
    t0 = int(joints.stamps_ns[0])
    odometry = Odometry(model, _seconds(joints.stamps_ns, t0), joints.positions)
    dist, rot = odometry.travel(spec.initial)
    if dist[-1] < 2 * settings.segment_length and rot[-1] < 2 * settings.segment_angle:
        raise InsufficientData(
            f"the robot barely moved ({dist[-1]:.2f} m, {np.degrees(rot[-1]):.0f} deg): "
            "drive the calibration manoeuvre (a spiral inwards, then outwards the other way)"
        )

    box = Box.from_spec(spec.initial, spec.bounds)
    if not box.names:
        raise InsufficientData("no parameter has a non-zero bound: nothing to estimate")
    timing = {"match_s": 0.0, "optimise_s": 0.0}

    def timed(stage: str, fn: Callable[..., Any], *args: Any) -> Any:
        t = time.perf_counter()
        out = fn(*args)
        timing[stage] += time.perf_counter() - t
        return out

    margin = float(spec.bounds.get("time_offset", 0.0))
    ks = key_set(
        log,
        odometry,
        t0,
        spec.initial,
        settings.segment_length,
        settings.segment_angle,
        settings.gap_factor,
        margin,
    )
    # Pass 1 deskews with the initial guess and runs DIRECT; pass 2 (scans only) deskews
    # and matches again with pass 1's solution and polishes from there, at the key spacing
    # chosen from pass 1's data (calib/spacing.py).
    refine = settings.refine_matches and log.scans is not None and settings.deskew
    keys_info: dict = {"chosen_by": "fixed" if settings.key_selection == "fixed" else "default"}
    points: list[np.ndarray] = []
    stages: list[tuple[str, int]] = []
    evaluations = 0

    def one_pass(
        ks: KeySet,
        p: dict[str, float],
        start: np.ndarray | None,
        previous: LaserMotions | None = None,
    ):
        nonlocal evaluations
        motions = timed(
            "match_s",
            laser_motions,
            log,
            odometry,
            t0,
            ks.keys,
            ks.times,
            p,
            settings,
            progress,
            ks.groups,
            previous,
        )
        cost, solution = timed(
            "optimise_s", _solve, motions, odometry, box, settings, progress, start
        )
        n_pass = len({name.split(":")[0] for name, _ in stages})
        stages.extend(
            (f"pass {n_pass + 1}: {name}", evaluations + i) for name, i in solution.stages
        )
        points.extend(solution.points)
        evaluations += solution.evaluations
        kept = int(solution.inliers.sum())
        total = len(solution.inliers)
        if kept <= len(box.names) or (kept < settings.min_pairs and kept < 0.5 * total):
            raise InsufficientData(
                f"{'none' if kept == 0 else f'only {kept}'} of {total} "
                "scan matches agree with odometry "
                f"(need {settings.min_pairs}), even at the best point of the search box: "
                "the initial values or the bounds are probably wrong"
                + _guess_hints(cost, box, solution.x, spec.initial)
            )
        return motions, cost, solution

    motions, cost, solution = one_pass(ks, dict(spec.initial), None)
    if refine:
        first_keys = ks.keys
        if settings.key_selection == "information":
            # The pilot is scan matching: its time counts in match_s (and in keys).
            chosen_at = time.perf_counter()
            ks, keys_info = timed(
                "match_s",
                _choose_spacing,
                log,
                odometry,
                t0,
                box,
                settings,
                ks,
                motions,
                cost,
                solution,
                margin,
            )
            keys_info["elapsed_s"] = time.perf_counter() - chosen_at
        # The same key instants: re-polish pass 1's matches (warm start); new ones: match.
        same = np.array_equal(first_keys, ks.keys) and settings.match.warm_refine
        motions, cost, solution = one_pass(
            ks, box.params(solution.x), solution.x, motions if same else None
        )
    good = motions.ok
    unc = assess(solution, box)
    final = box.params(solution.x)
    inlier_cost = PairCost(
        odometry,
        motions.key_times,
        cost.pairs[solution.inliers],
        cost.laser_motion[solution.inliers],
    )
    warnings += _warnings(unc, solution, len(good))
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
        evaluations=evaluations,
        elapsed_s=time.perf_counter() - started,
        timing=timing,
        observable=unc.observable,
        warnings=warnings,
        unobservable=unc.unobservable,
        at_edge=unc.at_edge,
        keys={
            "segment_length": ks.segment_length,
            "segment_angle": ks.segment_angle,
            **keys_info,
            "key_instants": len(ks.keys),
            "log_segments": int(len(np.unique(ks.groups))),
        },
        dropped_pairs=_dropped(motions, solution.inliers, ks.across_gaps),
        covariance=np.asarray(unc.covariance, dtype=float).tolist(),
    )
    # The whole optimisation, for the report's cost plot in the summary's units.
    result.details = replace(
        _details(cost, solution, unc, spec.initial, final, motions),
        evaluated=np.array(points),
        stages=stages,
        inlier_cost=inlier_cost,
        box=box,
    )
    if _disagree(cost, solution) and unc.at_edge:
        raise InsufficientData(
            f"the solution sits at the edge of the search box ({', '.join(unc.at_edge)}) "
            "and odometry still disagrees with scan matching by "
            f"{solution.sigma_position * 1e3:.0f} mm and "
            f"{math.degrees(solution.sigma_heading):.2f} deg "
            "per pair: the initial guess or the bounds are probably wrong"
            + _guess_hints(cost, box, solution.x, spec.initial),
            result,
        )
    if not unc.observable:
        hints = "; ".join(f"{n}: {hint(n, spec.model)}" for n in unc.unobservable)
        raise InsufficientData(
            f"not exciting enough: unobservable {list(unc.unobservable)} ({hints})", result
        )
    return result


# A solution whose pair errors are this large is no calibration: the guess or box is wrong.
DISAGREE_POSITION = 0.05  # robust position noise / median pair travel
DISAGREE_HEADING = math.radians(1.0)  # robust heading noise, rad per pair


def _disagree(cost: PairCost, solution: Solution) -> bool:
    """Whether odometry and laser motions disagree far beyond any sensor noise at the
    solution (its robust pair noise against the pairs' travel)."""
    step = float(np.median(np.hypot(cost.laser_motion[:, 0], cost.laser_motion[:, 1])))
    return (
        solution.sigma_position > DISAGREE_POSITION * max(step, 1e-3)
        or solution.sigma_heading > DISAGREE_HEADING
    )


def _guess_hints(
    cost: PairCost, box: Box, x: np.ndarray, initial: dict[str, float]
) -> str:
    """What in the initial guess looks wrong: angles in degrees, scale, laser heading, edges."""
    hints = [
        f"{name} = {value:g} rad: did you mean {name}_deg?"
        for name, value in initial.items()
        if is_angle(name) and abs(value) > math.pi
    ]
    p = box.params(x)
    odo, las = cost.displacements(p)
    odo_travel = float(np.sum(np.hypot(odo[:, 0], odo[:, 1])))
    las_travel = float(np.sum(np.hypot(las[:, 0], las[:, 1])))
    wheels = [n for n in box.fixed if n.startswith(("wheel_diameter", "wheel_radius"))]
    if not hints and las_travel > 0 and wheels and not 0.8 < odo_travel / las_travel < 1.25:
        values = ", ".join(f"{n} = {initial[n]:g} m" for n in wheels)
        hints.append(
            f"odometry travels {odo_travel / las_travel:.2f}x the distance scan matching "
            f"sees: {values} is probably wrong"
        )
    moving = np.hypot(las[:, 0], las[:, 1]) > 0.05
    if moving.sum() >= 3 and "laser_yaw" in initial:
        angle = np.arctan2(las[moving, 1], las[moving, 0]) - np.arctan2(
            odo[moving, 1], odo[moving, 0]
        )
        off = math.degrees(float(np.median(np.angle(np.exp(1j * angle)))))
        if abs(off) > 20.0:
            hints.append(
                f"the laser's motion points {off:.0f} deg away from the odometry's: laser_yaw "
                f"= {math.degrees(initial['laser_yaw']):g} deg is probably wrong"
            )
    edge = [n for n, v in zip(box.names, x, strict=True) if abs(v) > EDGE]
    if edge:
        hints.append(f"at the edge of the search box: {', '.join(edge)}")
    return ("; " + "; ".join(hints)) if hints else ""


REASONS = ("across_gap", "too_few_points", "overlap", "rmse", "outlier")


def _dropped(motions: LaserMotions, inliers: np.ndarray, across_gaps: int) -> dict[str, int]:
    """Pairs not used, by reason: not made across a gap in the log, rejected by the scan
    match (too few points, overlap, rmse), trimmed by the solver as outliers."""
    out = dict.fromkeys(REASONS, 0)
    out["across_gap"] = across_gaps
    for text in motions.reasons:
        reason = text.split(": ", 1)[-1]
        code = "too_few_points" if reason.startswith("too few") else reason.split()[0]
        out[code] = out.get(code, 0) + 1
    out["outlier"] = int(motions.ok.sum() - inliers.sum())
    return out


def _choose_spacing(
    log: LogData,
    odometry: Odometry,
    t0: int,
    box: Box,
    settings: Settings,
    ks: KeySet,
    motions: LaserMotions,
    cost: PairCost,
    solution: Solution,
    margin: float,
) -> tuple[KeySet, dict]:
    """The key spacing for the refining pass, by information (calib/spacing.py): the
    first pass's inlier pairs and a pilot of half-length pairs give the noise's growth
    with length; each candidate spacing's pairs give the information at the solution."""
    from calib import spacing

    p1 = box.params(solution.x)
    default = settings.segment_length
    ratio = settings.segment_angle / settings.segment_length
    info: dict = {"chosen_by": "default: too few pairs for a pilot"}
    long_pairs = cost.pairs[solution.inliers]
    if len(long_pairs) < 8:
        return ks, info
    long_err = cost.pair_errors(p1)[solution.inliers]
    long_len = spacing.pair_lengths(odometry, motions.key_times, long_pairs, p1)
    # The pilot: from the first key of evenly spread pairs to the scan halfway along.
    candidates = _candidates(log, t0)
    dist, _ = odometry.travel(p1)
    travel = np.interp(joint_clock(candidates, p1), odometry.times, dist)
    pick = np.unique(np.linspace(0, len(long_pairs) - 1, spacing.PILOT_PAIRS).round().astype(int))
    pilot = []
    for i, j in long_pairs[pick]:
        lo, hi = int(ks.keys[i]), int(ks.keys[j])
        target = 0.5 * (travel[lo] + travel[hi])
        mid = lo + int(np.argmin(np.abs(travel[lo : hi + 1] - target)))
        if lo < mid < hi:
            pilot.append((lo, mid))
    if len(pilot) < 8:
        return ks, info
    pilot_keys = np.asarray(pilot).ravel()
    pilot_times = candidates[pilot_keys]
    pilot_pairs = np.arange(len(pilot_keys)).reshape(-1, 2)
    if log.scans is None:  # a pose stream has no scans to match again
        return ks, info
    pm = scan_motions(
        log.scans,
        pilot_keys,
        pilot_times,
        pilot_pairs,
        odometry,
        t0,
        p1,
        settings.match,
        settings.deskew,
    )
    if int(pm.ok.sum()) < 8:
        info["chosen_by"] = "default: too few good pilot matches"
        return ks, info
    pc = PairCost(odometry, pilot_times, pilot_pairs[pm.ok], pm.motion[pm.ok])
    short_err = pc.pair_errors(p1)
    short_len = spacing.pair_lengths(odometry, pilot_times, pilot_pairs[pm.ok], p1)
    noise = spacing.NoiseModel.fit(short_err, short_len, long_err, long_len)
    # Good shares comparable with the first pass's (matched and within its chi-square).
    rows = 3 if settings.use_heading else 2
    white = short_err[:, :rows] / noise.sigmas(short_len)[:, :rows]
    within = np.sum(white**2, axis=1) < chi2_quantile(settings.solve.trim_probability, rows)
    shares = (float(within.sum()) / len(pm.ok), float(solution.inliers.sum()) / len(motions.ok))
    rows_out = []
    sets = {}
    for s in sorted({*spacing.CANDIDATES, default}):
        c = (
            ks
            if s == default
            else key_set(log, odometry, t0, p1, s, s * ratio, settings.gap_factor, margin)
        )
        pairs = make_pairs(len(c.keys), settings.pairing, c.groups)
        lengths = spacing.pair_lengths(odometry, c.times, pairs, p1)
        share = spacing.good_share(float(np.median(lengths)), noise, shares)
        fisher = share * spacing.information(
            odometry, c.times, pairs, box, solution.x, noise.sigmas(lengths), settings.use_heading
        )
        logdet, worst = spacing.score(fisher)
        sets[s] = c
        rows_out.append(
            {
                "segment_length": s,
                "segment_angle": s * ratio,
                "pairs": len(pairs),
                "good_share": share,
                "logdet": logdet,
                "worst_sigma_fraction": worst,
            }
        )
    best, why = spacing.choose(rows_out, default, len(box.names))
    info = {
        "chosen_by": why,
        "first_pass_segment_length": default,
        "pilot_pairs": int(pm.ok.sum()),
        "noise_model": noise.to_json(),
        "good_share": {"pilot": shares[0], "first_pass": shares[1]},
        "candidates": rows_out,
    }
    return sets[best["segment_length"]], info


def _warnings(unc: Uncertainty, solution: Solution, n_pairs: int) -> list[str]:
    out = [
        f"{n} ended at the edge of its search box: widen [bounds]"
        for n in unc.at_edge
        if n != "time_offset"
    ]
    if "time_offset" in unc.at_edge:
        out.append(
            "the laser and joint clocks disagree by more than the time_offset box allows: "
            "check how both are stamped (one host clock? fakes playing on different clocks?) "
            "or widen [bounds] time_offset"
        )
    trimmed = n_pairs - int(solution.inliers.sum())
    if trimmed > 0.2 * n_pairs:
        clock = "" if "time_offset" in unc.std else (
            "; if the laser and joint clocks may disagree, estimate time_offset "
            "(give it in [initial] and [bounds])"
        )
        out.append(
            f"{trimmed} of {n_pairs} pairs were outliers: check slip, clock, or the scans{clock}"
        )
    if solution.sigma2 > 4.0:
        out.append(f"residuals are {np.sqrt(solution.sigma2):.1f}x their noise estimate")
    return out


def _details(
    cost: PairCost,
    solution: Solution,
    unc: Uncertainty,
    initial: dict[str, float],
    final: dict[str, float],
    motions: LaserMotions,
) -> Details:
    """Arrays a report plots: trajectories, per-pair errors, the cost history."""
    return Details(
        key_times=motions.key_times,
        pairs=cost.pairs,
        laser_motion=cost.laser_motion,
        odometry=cost.odometry,
        errors_before=cost.pair_errors(initial),
        errors_after=cost.pair_errors(final),
        inliers=solution.inliers,
        history=np.asarray(solution.history),
        singular_values=unc.singular_values,
        estimated=tuple(unc.std),
        sigma_position=solution.sigma_position,
        sigma_heading=solution.sigma_heading,
        match_reasons=list(motions.reasons),
    )
