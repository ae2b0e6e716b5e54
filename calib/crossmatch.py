"""Cross-laser matches: two lasers' scans of the same instant matched against each other.

Where two lasers see the same walls, laser B's scan matched against laser A's scan taken
at (nearly) the same instant measures B's pose in A's frame, which depends only on their
two mounts (and the odometry's motion between the two scans' stamps, a few centimetres).
For each key instant of laser A (``calib.keys``): B's scan nearest in time on the joint
clock, if within ``max_dt_fraction`` of B's scan period; both scans deskewed by the
odometry, each to its own middle beam (as the pairs are); an overlap test in the robot
frame under the current parameters (the share of B's points with one of A's within
``overlap_distance``); then B's overlapping points registered to A's scan by the engine's
matcher (``calib.motions.match_all``: KISS-ICP, the point-to-line polish, its quality
checks), the guess from the current laser poses and odometry.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from calib.keys import candidates
from calib.matching import MatchSettings
from calib.motions import FULL, WARM, Task, deskewed_points, match_all
from calib.odometry import Odometry
from contract.arrays import LogData, Scans
from contract.params import joint_clock, laser_pose, laser_view
from contract.se2 import compose, inverse, relative, transform_points


@dataclass(frozen=True)
class CrossSettings:
    """When and how two lasers' scans are matched against each other."""

    # B's scan nearest A's is used when its middle beam is within this share of B's scan
    # period of A's (on the joint clock; 0.5: the nearest, wherever B's stream has no
    # gap). The odometry bridges the difference (a few centimetres of motion; the term
    # models it, time offsets included).
    max_dt_fraction: float = 0.5
    # Overlap in the robot frame: a point of B's "is seen by A" with one of A's points
    # this close (m; generous: the guess is off by up to the search box, 2.5 deg).
    overlap_distance: float = 0.25
    # A scan pair is matched when at least this share of B's points is seen by A; only
    # those points are matched (the rest lie outside A's view).
    min_overlap: float = 0.3
    # The term joins the solve with at least this many usable matches (and after the
    # solve, this many agreeing), else it is left out and the result says why.
    min_matches: int = 10


@dataclass(frozen=True)
class CrossMatches:
    """Matches of laser ``b``'s scans against laser ``a``'s: the two scans' laser-clock
    times (s, middle beams), B's pose in A's frame per match (C, 3), which are usable, and
    the candidates' counts (for people)."""

    a: str
    b: str
    times_a: np.ndarray
    times_b: np.ndarray
    scans: np.ndarray  # (C, 2): the scan indices in A's and B's streams
    motion: np.ndarray
    ok: np.ndarray
    overlap: np.ndarray  # the overlap share of each candidate pair in the robot frame
    candidates: int  # A's key instants
    close: int  # those with a B scan close enough in time
    overlapping: int  # those that passed the overlap test
    reasons: list[str] = field(default_factory=list)

    @property
    def usable(self) -> int:
        return int(self.ok.sum())


def _nearest(times: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Index of the sample of sorted ``times`` nearest each of ``t``."""
    k = np.clip(np.searchsorted(times, t), 1, max(len(times) - 1, 1))
    left = times[k - 1]
    right = times[np.minimum(k, len(times) - 1)]
    return np.where(np.abs(t - left) <= np.abs(right - t), k - 1, k).clip(0, len(times) - 1)


def _period(scans: Scans) -> float:
    dt = np.diff(scans.stamps_ns) * 1e-9
    return float(np.median(dt)) if dt.size else 0.0


def cross_matches(
    log: LogData, odometry: Odometry, t0: int, a: str, b: str, keys_a: np.ndarray,
    params: dict[str, float], match: MatchSettings, settings: CrossSettings, deskew: bool,
    previous: CrossMatches | None = None,
    progress: Callable[[str, int, int], None] | None = None,
    points_a: Mapping[int, np.ndarray] | None = None,
) -> CrossMatches:
    """Laser ``b``'s scans matched against laser ``a``'s at A's key scans ``keys_a``,
    under parameters ``params`` (every laser's dotted names). With ``previous`` (the same
    scan pairs matched under other parameters), each usable one is only polished again;
    ``progress("cross-match", done, total)`` after each match; ``points_a``: A's key scans
    already deskewed under these parameters, by scan index (``LaserMotions.key_points``:
    the same points, not deskewed twice)."""
    pa, pb = laser_view(params, a), laser_view(params, b)
    sa, sb = log.lasers[a], log.lasers[b]
    mid_a, mid_b = candidates(log.laser(a), t0), candidates(log.laser(b), t0)
    ja, jb = joint_clock(mid_a, pa), joint_clock(mid_b, pb)
    keys_a = np.asarray(keys_a, dtype=int)
    near = _nearest(jb, ja[keys_a])
    close = np.abs(jb[near] - ja[keys_a]) <= settings.max_dt_fraction * _period(sb)
    pairs = np.column_stack((keys_a[close], near[close])).astype(int)
    if previous is not None:  # the same scan pairs as before: polished again if usable
        pairs = previous.scans[previous.ok]
    xa, xb = np.array(laser_pose(pa)), np.array(laser_pose(pb))
    samples = odometry.sample_poses(params)
    robot_a = odometry.poses_at(ja[pairs[:, 0]], params, samples)
    robot_b = odometry.poses_at(jb[pairs[:, 1]], params, samples)
    guesses = compose(compose(inverse(xa), relative(robot_a, robot_b)), xb).reshape(-1, 3)
    if previous is not None:
        guesses = previous.motion[previous.ok]
    tasks: list[Task] = []
    shares = np.zeros(len(pairs))
    for n, (ka, kb) in enumerate(pairs):
        target = points_a.get(int(ka)) if points_a else None
        if target is None:
            target = deskewed_points(sa, int(ka), odometry, t0, pa, xa, robot_a[n], deskew,
                                     samples)
        source = deskewed_points(sb, int(kb), odometry, t0, pb, xb, robot_b[n], deskew, samples)
        seen = _seen(target, transform_points(guesses[n], source), settings.overlap_distance)
        shares[n] = float(seen.mean()) if len(seen) else 0.0
        if shares[n] >= settings.min_overlap:
            tasks.append((target, source[seen], guesses[n], FULL if previous is None else WARM))
    overlapping = shares >= settings.min_overlap
    motion = guesses.copy()
    ok = np.zeros(len(pairs), dtype=bool)
    reasons = [f"scans {ka}-{kb}: overlap {s:.2f} < {settings.min_overlap}"
               for (ka, kb), s in zip(pairs[~overlapping], shares[~overlapping], strict=True)]
    rows = np.flatnonzero(overlapping)
    for done, (row, m) in enumerate(zip(rows, match_all(tasks, match), strict=True), 1):
        motion[row], ok[row] = m.pose, m.ok
        if progress:
            progress("cross-match", done, len(rows))
        if not m.ok:
            reasons.append(f"scans {pairs[row, 0]}-{pairs[row, 1]}: {m.reason}")
    return CrossMatches(
        a, b, mid_a[pairs[:, 0]], mid_b[pairs[:, 1]], pairs, motion, ok, shares,
        previous.candidates if previous else len(keys_a),
        previous.close if previous else int(close.sum()), int(overlapping.sum()), reasons,
    )


def _seen(target: np.ndarray, source: np.ndarray, distance: float) -> np.ndarray:
    """Which source points have a target point within ``distance`` (both in one frame)."""
    if len(target) == 0 or len(source) == 0:
        return np.zeros(len(source), dtype=bool)
    d, _ = cKDTree(target).query(source, distance_upper_bound=distance)
    return np.isfinite(d)


@dataclass
class CrossPair:
    """Two lasers whose scans may be matched against each other, and whether (and why
    not) their cross term is in the solve."""

    a: str
    b: str
    matches: CrossMatches | None = None
    left_out: str = ""  # why its term is not in the solve ("" = it is)
    agreeing: int = 0  # its matches kept by the solve's trimming

    @property
    def label(self) -> str:
        return f"{self.a}-{self.b}"


def judge(m: CrossMatches, settings: CrossSettings) -> str:
    """Why the matches are too few for the term to join the solve ("": enough)."""
    if m.usable >= settings.min_matches:
        return ""
    if m.close < settings.min_matches:
        return (f"only {m.close} of {m.candidates} key scans of {m.a} have a scan of {m.b} "
                f"within {settings.max_dt_fraction:.0%} of its period")
    if m.overlapping < settings.min_matches:
        share = float(np.median(m.overlap)) if len(m.overlap) else 0.0
        return (f"the views of {m.a} and {m.b} do not overlap: {m.overlapping} of {m.close} "
                f"scan pairs at the same instant share {settings.min_overlap:.0%} of {m.b}'s "
                f"points with {m.a}'s (median {share:.0%}; {settings.min_matches} needed)")
    return (f"only {m.usable} of {m.overlapping} overlapping scan pairs matched "
            f"(need {settings.min_matches})")


__all__ = ["CrossMatches", "CrossPair", "CrossSettings", "cross_matches", "judge"]
