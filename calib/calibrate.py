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
from calib.pairs import key_instants, make_pairs
from calib.solve import Box, Optimiser, Solution, SolveSettings
from calib.uncertainty import EDGE, Uncertainty, assess
from contract.arrays import LogData
from contract.params import hint, is_angle
from contract.robotfile import RobotSpec

Progress = Callable[[str, int, int], None]


@dataclass(frozen=True)
class Settings:
    """Engine settings; the defaults are the ones measured best (see bench/)."""

    segment_length: float = 0.5  # m of travel between key instants
    segment_angle: float = 0.5  # rad of rotation between key instants
    pairing: str = "consecutive"
    use_heading: bool = True
    deskew: bool = True
    refine_matches: bool = True  # deskew + match again with the first solution
    min_pairs: int = 10
    match: MatchSettings = field(default_factory=MatchSettings)
    solve: SolveSettings = field(default_factory=SolveSettings)


def settings_from_table(table: dict, base: Settings | None = None) -> Settings:
    """Settings from a ``[calibration]`` table (or command-line overrides in its keys),
    checked by the robot file's model; RobotFileError names the key."""
    from contract.robotcheck import calibration_overrides

    return replace(base or Settings(), **calibration_overrides(table))


def settings_from_spec(spec: RobotSpec, base: Settings | None = None) -> Settings:
    """Settings with a loaded robot file's validated ``[calibration]`` overrides."""
    return replace(base or Settings(), **spec.calibration)


class InsufficientData(Exception):
    """The log cannot calibrate: too short, no motion, or parameters unobservable."""

    def __init__(self, message: str, result: Result | None = None) -> None:
        super().__init__(message)
        self.result = result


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
    details: dict = field(default_factory=dict)  # arrays for plots, not serialised

    def to_json(self) -> dict:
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
            "observability": {
                "singular_values": [float(v) for v in self.details.get("singular_values", [])],
                "estimated": list(self.details.get("estimated", ())),
            },
            "noise": {
                "position": self.details.get("sigma_position"),
                "heading": self.details.get("sigma_heading"),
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


def select_keys(
    log: LogData, odometry: Odometry, t0: int, p: dict[str, float], settings: Settings
) -> tuple[np.ndarray, np.ndarray]:
    """Key instants (indices of scans or poses) and their laser-clock times."""
    candidates = _candidates(log, t0)
    t_joint = candidates - p["time_offset"]
    inside = (t_joint >= odometry.times[0]) & (t_joint <= odometry.times[-1])
    idx = np.flatnonzero(inside)
    if len(idx) < 2:
        raise InsufficientData("scans/poses and joint states do not overlap in time")
    dist, rot = odometry.travel(p)
    travel = np.interp(t_joint[idx], odometry.times, dist)
    rotation = np.interp(t_joint[idx], odometry.times, rot)
    keys = idx[key_instants(travel, rotation, settings.segment_length, settings.segment_angle)]
    return keys, candidates[keys]


def laser_motions(
    log: LogData,
    odometry: Odometry,
    t0: int,
    keys: np.ndarray,
    key_times: np.ndarray,
    p: dict[str, float],
    settings: Settings,
    progress: Progress | None = None,
) -> LaserMotions:
    """The laser's motion for each pair of key instants (scans deskewed with p)."""
    pairs = make_pairs(len(keys), settings.pairing)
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

    keys, key_times = select_keys(log, odometry, t0, spec.initial, settings)
    # Pass 1 deskews with the initial guess and runs DIRECT; pass 2 (scans only) deskews
    # and matches again with pass 1's solution and polishes from there.
    refine = settings.refine_matches and log.scans is not None and settings.deskew
    p, start, evaluations = dict(spec.initial), None, 0
    points: list[np.ndarray] = []
    stages: list[tuple[str, int]] = []
    for n_pass in range(2 if refine else 1):
        motions = timed(
            "match_s", laser_motions, log, odometry, t0, keys, key_times, p, settings, progress
        )
        cost, solution = timed(
            "optimise_s", _solve, motions, odometry, box, settings, progress, start
        )
        stages += [(f"pass {n_pass + 1}: {name}", evaluations + i) for name, i in solution.stages]
        points += solution.points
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
        p, start = box.params(solution.x), solution.x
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
        details=_details(cost, solution, unc, spec.initial, final, motions),
    )
    # The whole optimisation, for the report's cost plot in the summary's units.
    result.details.update(
        evaluated=np.array(points), stages=stages, inlier_cost=inlier_cost, box=box
    )
    if _disagree(cost, final) and unc.at_edge:
        raise InsufficientData(
            f"the solution sits at the edge of the search box ({', '.join(unc.at_edge)}) "
            "and odometry still disagrees with scan matching by "
            f"{cost.sigma_position * 1e3:.0f} mm and {math.degrees(cost.sigma_heading):.2f} deg "
            "per pair: the initial guess or the bounds are probably wrong"
            + _guess_hints(cost, box, solution.x, spec.initial),
            result,
        )
    if not unc.observable:
        hints = "; ".join(
            f"{n}: {hint(n, spec.model)}" for n in unc.unobservable
        )
        raise InsufficientData(
            f"not exciting enough: unobservable {list(unc.unobservable)} ({hints})", result
        )
    return result


# A solution whose pair errors are this large is no calibration: the guess or box is wrong.
DISAGREE_POSITION = 0.05  # robust position noise / median pair travel
DISAGREE_HEADING = math.radians(1.0)  # robust heading noise, rad per pair


def _disagree(cost: PairCost, p: dict[str, float]) -> bool:
    """Whether odometry and laser motions disagree far beyond any sensor noise at ``p``."""
    step = float(np.median(np.hypot(cost.laser_motion[:, 0], cost.laser_motion[:, 1])))
    return (
        cost.sigma_position > DISAGREE_POSITION * max(step, 1e-3)
        or cost.sigma_heading > DISAGREE_HEADING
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


def _warnings(unc: Uncertainty, solution: Solution, n_pairs: int) -> list[str]:
    out = [f"{n} ended at the edge of its search box: widen [bounds]" for n in unc.at_edge]
    trimmed = n_pairs - int(solution.inliers.sum())
    if trimmed > 0.2 * n_pairs:
        out.append(f"{trimmed} of {n_pairs} pairs were outliers: check slip, clock, or the scans")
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
) -> dict:
    """Arrays a report plots: trajectories, per-pair errors, the cost history."""
    err_before = cost.pair_errors(initial)
    err_after = cost.pair_errors(final)
    return {
        "key_times": motions.key_times,
        "pairs": cost.pairs,
        "laser_motion": cost.laser_motion,
        "odometry": cost.odometry,
        "errors_before": err_before,
        "errors_after": err_after,
        "inliers": solution.inliers,
        "history": np.asarray(solution.history),
        "singular_values": unc.singular_values,
        "estimated": tuple(unc.std),
        "sigma_position": cost.sigma_position,
        "sigma_heading": cost.sigma_heading,
        "match_reasons": motions.reasons,
    }
