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

import numpy as np

from calib.cost import PairCost
from calib.odometry import Odometry
from calib.solve import Box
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
    odometry: Odometry, key_times: np.ndarray, pairs: np.ndarray, p: dict[str, float]
) -> np.ndarray:
    """Odometry travel (m) between each pair's key instants."""
    dist, _ = odometry.travel(p)
    at = np.interp(joint_clock(key_times, p), odometry.times, dist)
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
    from calib.motions import laser_of_robot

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
