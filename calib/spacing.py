"""Key-instant spacing from the data: the spacing whose pairs carry the most information.

How a pair's error grows with its length decides the best spacing. With a noise that does
not grow (precise matches, as simulated), a pair's information grows with the square of
its length (every parameter's effect on a displacement grows with it) and the number of
pairs falls with it: longer is better. With a noise proportional to length (wheel slip,
scan matching in clutter, a narrow field of view: real logs), the information per metre
of driving falls with length: shorter is better.

The first pass's matches measure the noise at its spacing; a small pilot of half-length
pairs (a few extra matches) measures it at half that. A noise model sigma(L) = a + b L
through the two and each candidate spacing's pairs (key instants from odometry, no
matching) give the information matrix at the first solution; the candidate with the
largest log-det, discounted by its expected share of good matches, wins, unless the
default is within ``MIN_GAIN`` of it. Information-gain selection of data as in online
calibration (keep a batch only when it adds information), applied to the key spacing.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from calib.cost import PairCost
from calib.keys import KeySet, candidates, key_set
from calib.motions import LaserMotions, laser_of_robot, scan_motions
from calib.odometry import Odometry
from calib.pairs import make_pairs
from calib.settings import Settings
from calib.solve import Box, Solution, chi2_quantile
from contract.arrays import LogData
from contract.params import joint_clock, laser_pose
from contract.se2 import relative

CANDIDATES = (0.25, 0.3, 0.4, 0.5)  # m between key instants; the angle step scales alike
PILOT_PAIRS = 16  # half-length pairs matched to measure the noise's growth with length
# A shorter spacing (more pairs, more matching time) must shrink the geometric mean of
# the predicted sigmas by at least this fraction.
MIN_GAIN = 0.1


def robust_sigma(values: np.ndarray, floor: float) -> float:
    """1.4826 x the median absolute deviation from the median."""
    values = np.asarray(values, dtype=float).ravel()
    if values.size == 0:
        return floor
    mad = np.median(np.abs(values - np.median(values)))
    return max(1.4826 * float(mad), floor)


@dataclass(frozen=True)
class NoiseModel:
    """Per-pair noise sigma(L) = a + b * L (position m, heading rad; L in m of travel)."""

    position: tuple[float, float]
    heading: tuple[float, float]
    lengths: tuple[float, float]  # the pilot's and the first pass's median lengths
    measured_position: tuple[float, float]
    measured_heading: tuple[float, float]

    @staticmethod
    def _line(l_short: float, s_short: float, l_long: float, s_long: float):
        span = max(l_long - l_short, 1e-6)
        b = max((s_long - s_short) / span, 0.0)
        a = max(s_short - b * l_short, 0.05 * min(s_short, s_long))
        return a, b

    @classmethod
    def fit(
        cls,
        short_err: np.ndarray,
        short_len: np.ndarray,
        long_err: np.ndarray,
        long_len: np.ndarray,
    ) -> NoiseModel:
        ls, ll = float(np.median(short_len)), float(np.median(long_len))
        ps = robust_sigma(short_err[:, :2], 1e-5)
        pl = robust_sigma(long_err[:, :2], 1e-5)
        hs = robust_sigma(short_err[:, 2], 1e-6)
        hl = robust_sigma(long_err[:, 2], 1e-6)
        position, heading = cls._line(ls, ps, ll, pl), cls._line(ls, hs, ll, hl)
        return cls(position, heading, (ls, ll), (ps, pl), (hs, hl))

    def sigmas(self, lengths: np.ndarray) -> np.ndarray:
        """(P, 3) sigma of dx, dy, dtheta for pairs of the given lengths."""
        pos = self.position[0] + self.position[1] * lengths
        head = self.heading[0] + self.heading[1] * lengths
        return np.column_stack((pos, pos, head))

    def to_json(self) -> dict:
        return {
            "position_a_m": self.position[0],
            "position_b_per_m": self.position[1],
            "heading_a_rad": self.heading[0],
            "heading_b_rad_per_m": self.heading[1],
            "pilot_length_m": self.lengths[0],
            "first_pass_length_m": self.lengths[1],
            "measured_position_m": list(self.measured_position),
            "measured_heading_rad": list(self.measured_heading),
        }


def pair_lengths(
    odometry: Odometry, key_times: np.ndarray, pairs: np.ndarray, params: dict[str, float]
) -> np.ndarray:
    """Odometry travel (m) between each pair's key instants."""
    dist, _ = odometry.travel(params)
    at = np.interp(joint_clock(key_times, params), odometry.times, dist)
    return np.abs(at[pairs[:, 1]] - at[pairs[:, 0]])


def information(
    odometry: Odometry,
    key_times: np.ndarray,
    pairs: np.ndarray,
    box: Box,
    x: np.ndarray,
    sigmas: np.ndarray,
    use_heading: bool = True,
    step: float = 1e-6,
) -> np.ndarray:
    """Fisher information (n, n) in the box's scaled coordinates of pairs whose laser
    motion is the one odometry predicts at x (no matching), each pair's errors whitened
    by ``sigmas`` (P, 3)."""
    p = box.params(x)
    poses = odometry.poses_at(joint_clock(key_times, p), p)
    robot = relative(poses[pairs[:, 0]], poses[pairs[:, 1]])
    extrinsic = np.array(laser_pose(p))
    cost = PairCost(odometry, key_times, pairs, laser_of_robot(extrinsic, robot))
    rows = 3 if use_heading else 2
    cols = []
    for k in range(len(x)):
        dx = np.zeros_like(x)
        dx[k] = step
        plus = cost.pair_errors(box.params(x + dx))[:, :rows]
        minus = cost.pair_errors(box.params(x - dx))[:, :rows]
        cols.append(((plus - minus) / (2 * step) / sigmas[:, :rows]).ravel())
    jac = np.column_stack(cols)
    return jac.T @ jac


def good_share(length: float, noise: NoiseModel, shares: tuple[float, float]) -> float:
    """Expected share of good pairs at a length, linear between the pilot's and the
    first pass's measured shares (no better than the best measured beyond them)."""
    (ls, ll), (fs, fl) = noise.lengths, shares
    if ll - ls <= 1e-6:
        return fl
    f = fs + (fl - fs) * (length - ls) / (ll - ls)
    return float(np.clip(f, 0.0, max(fs, fl)))


def score(info: np.ndarray) -> tuple[float, float]:
    """log-det of the information and the worst predicted sigma (fraction of the box)."""
    sign, logdet = np.linalg.slogdet(info)
    if sign <= 0:
        return -np.inf, np.inf
    worst = float(np.sqrt(np.max(np.diag(np.linalg.inv(info)))))
    return float(logdet), worst


def choose(candidates: list[dict], default: float, n_params: int) -> tuple[dict, str]:
    """The candidate to use and why. ``candidates``: dicts with segment_length, logdet."""
    base = next(c for c in candidates if c["segment_length"] == default)
    best = max(candidates, key=lambda c: c["logdet"])
    if not np.isfinite(best["logdet"]):
        return base, "default: no candidate has full-rank information"
    if best is base:
        return base, "information"
    gain = 1.0 - float(np.exp(-(best["logdet"] - base["logdet"]) / (2 * n_params)))
    if np.isfinite(base["logdet"]) and gain < MIN_GAIN:
        return base, f"information (gain {gain:.2f} of a shorter spacing < {MIN_GAIN})"
    return best, "information"


def choose_spacing(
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
) -> tuple[KeySet, dict[str, Any]]:
    """The key spacing for the refining pass, by information (calib/py): the
    first pass's inlier pairs and a pilot of half-length pairs give the noise's growth
    with length; each candidate spacing's pairs give the information at the solution."""
    p1 = box.params(solution.x)
    default = settings.segment_length
    ratio = settings.segment_angle / settings.segment_length
    info: dict[str, Any] = {"chosen_by": "default: too few pairs for a pilot"}
    long_pairs = cost.pairs[solution.inliers]
    if len(long_pairs) < 8:
        return ks, info
    long_err = cost.pair_errors(p1)[solution.inliers]
    long_len = pair_lengths(odometry, motions.key_times, long_pairs, p1)
    # The pilot: from the first key of evenly spread pairs to the scan halfway along.
    found = candidates(log, t0)
    dist, _ = odometry.travel(p1)
    travel = np.interp(joint_clock(found, p1), odometry.times, dist)
    pick = np.unique(np.linspace(0, len(long_pairs) - 1, PILOT_PAIRS).round().astype(int))
    pilot: list[tuple[int, int]] = []
    for i, j in long_pairs[pick]:
        lo, hi = int(ks.keys[i]), int(ks.keys[j])
        target = 0.5 * (travel[lo] + travel[hi])
        mid = lo + int(np.argmin(np.abs(travel[lo : hi + 1] - target)))
        if lo < mid < hi:
            pilot.append((lo, mid))
    if len(pilot) < 8:
        return ks, info
    pilot_keys = np.asarray(pilot).ravel()
    pilot_times = found[pilot_keys]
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
    short_len = pair_lengths(odometry, pilot_times, pilot_pairs[pm.ok], p1)
    noise = NoiseModel.fit(short_err, short_len, long_err, long_len)
    # Good shares comparable with the first pass's (matched and within its chi-square).
    rows = 3 if settings.use_heading else 2
    white = short_err[:, :rows] / noise.sigmas(short_len)[:, :rows]
    within = np.sum(white**2, axis=1) < chi2_quantile(settings.solve.trim_probability, rows)
    shares = (float(within.sum()) / len(pm.ok), float(solution.inliers.sum()) / len(motions.ok))
    rows_out: list[dict[str, Any]] = []
    sets: dict[float, KeySet] = {}
    for s in sorted({*CANDIDATES, default}):
        c = (
            ks
            if s == default
            else key_set(log, odometry, t0, p1, s, s * ratio, settings.gap_factor, margin)
        )
        pairs = make_pairs(len(c.keys), settings.pairing, c.groups)
        lengths = pair_lengths(odometry, c.times, pairs, p1)
        share = good_share(float(np.median(lengths)), noise, shares)
        fisher = share * information(
            odometry, c.times, pairs, box, solution.x, noise.sigmas(lengths), settings.use_heading
        )
        logdet, worst = score(fisher)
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
    best, why = choose(rows_out, default, len(box.names))
    info = {
        "chosen_by": why,
        "first_pass_segment_length": default,
        "pilot_pairs": int(pm.ok.sum()),
        "noise_model": noise.to_json(),
        "good_share": {"pilot": shares[0], "first_pass": shares[1]},
        "candidates": rows_out,
    }
    return sets[best["segment_length"]], info
