"""The optimiser: box scaling, NLopt DIRECT, least-squares polish, noise estimate, trimming."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import nlopt
import numpy as np
from scipy.optimize import least_squares

from calib.cost import MIN_HEADING, MIN_POSITION, PairCost

if TYPE_CHECKING:
    from calib.multicost import LasersCost


@dataclass(frozen=True)
class Box:
    """The search box: estimated parameters scaled to x in [-1, 1], the rest fixed."""

    names: tuple[str, ...]
    center: np.ndarray
    half: np.ndarray
    fixed: dict[str, float]

    @classmethod
    def from_spec(cls, initial: dict[str, float], bounds: dict[str, float]) -> Box:
        names = tuple(n for n in initial if bounds.get(n, 0.0) > 0.0)
        return cls(
            names,
            np.array([initial[n] for n in names]),
            np.array([bounds[n] for n in names]),
            dict(initial),
        )

    def params(self, x: np.ndarray) -> dict[str, float]:
        p = dict(self.fixed)
        p.update(zip(self.names, (self.center + self.half * np.asarray(x)).tolist(), strict=True))
        return p


@dataclass(frozen=True)
class SolveSettings:
    # Start: a local least-squares solve from the box centre; DIRECT-L (the reference's
    # global search) only when that start looks poor (at the box's edge, not converged, or
    # more than ``max_start_outliers`` of the pairs beyond the trimming quantile), and then
    # the better of the two. local_start = False: always DIRECT, as the reference.
    local_start: bool = True
    max_start_outliers: float = 0.2
    direct_evaluations: int = 3000
    robust_scale: float = 3.0  # soft-L1 scale, in noise sigmas
    trim_probability: float = 0.999  # pairs beyond this chi-square quantile are outliers
    noise_rounds: int = 3


@dataclass
class Solution:
    x: np.ndarray
    inliers: np.ndarray
    jacobian: np.ndarray
    residuals: np.ndarray
    evaluations: int
    history: list[float] = field(default_factory=list)
    points: list[np.ndarray] = field(default_factory=list)  # every evaluated x, in order
    stages: list[tuple[str, int]] = field(default_factory=list)  # (stage, first evaluation)
    sigma_position: float = 0.0  # m: the robust pair noise the residuals are whitened by
    sigma_heading: float = 0.0  # rad

    @property
    def dof(self) -> int:
        return max(self.residuals.size - self.x.size, 1)

    @property
    def sigma2(self) -> float:
        """Residual variance factor (1 where the noise model is right)."""
        return float(np.sum(self.residuals**2) / self.dof)


def _soft_l1(r: np.ndarray, scale: float) -> float:
    z = (r / scale) ** 2
    return float(np.sum(2.0 * (np.sqrt(1.0 + z) - 1.0)) * scale * scale)


def chi2_quantile(probability: float, dof: int) -> float:
    """The chi-square quantile (scipy.stats.chi2.ppf) by bisection on the regularised lower
    incomplete gamma function: scipy.stats alone takes 0.3 s to import."""

    def cdf(x: float) -> float:
        s, h = 0.5 * dof, 0.5 * x
        term = total = 1.0 / s
        n = 1
        while term > 1e-17 * total:
            term *= h / (s + n)
            total += term
            n += 1
        return math.exp(s * math.log(h) - h - math.lgamma(s)) * total

    lo, hi = 0.0, max(10.0 * dof, 100.0)
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if cdf(mid) < probability else (lo, mid)
    return 0.5 * (lo + hi)


def _robust_sigma(values: np.ndarray, floor: float) -> float:
    mad = np.median(np.abs(values - np.median(values)))
    return max(1.4826 * float(mad), floor)


class Optimiser:
    """Minimise a PairCost over a Box: DIRECT inside the box, then a local polish."""

    def __init__(self, cost: PairCost | LasersCost, box: Box,
                 settings: SolveSettings | None = None) -> None:
        # Its own copy: the noise it estimates whitens this copy's residuals and goes out in
        # the Solution, never into the caller's cost.
        self.cost = replace(cost)
        self.box = box
        self.settings = settings or SolveSettings()
        self.evaluations = 0
        self.history: list[float] = []
        self.points: list[np.ndarray] = []
        self.stages: list[tuple[str, int]] = []
        self._best = np.inf
        self.used_direct = False

    def _stage(self, name: str) -> None:
        self.stages.append((name, self.evaluations))

    def _residuals(self, x: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
        self.evaluations += 1
        self.points.append(np.array(x, dtype=float))
        r = self.cost.residuals(self.box.params(x))
        return r if mask is None else r[mask]

    def _record(self, value: float) -> None:
        self._best = min(self._best, value)
        self.history.append(self._best)

    def direct(self, progress: Callable[[int, int], None] | None = None) -> np.ndarray:
        """Global search in the scaled box with NLopt's locally biased DIRECT."""
        n = len(self.box.names)
        budget = self.settings.direct_evaluations
        scale = self.settings.robust_scale

        def objective(x: np.ndarray, grad: np.ndarray) -> float:
            value = _soft_l1(self._residuals(x), scale)
            self._record(value)
            if progress and self.evaluations % 200 == 0:
                progress(self.evaluations, budget)
            return value

        opt = nlopt.opt(nlopt.GN_DIRECT_L, n)
        opt.set_lower_bounds(-np.ones(n))
        opt.set_upper_bounds(np.ones(n))
        opt.set_min_objective(objective)
        opt.set_maxeval(budget)
        x = opt.optimize(np.zeros(n))
        return np.asarray(x)

    def start(self, progress: Callable[[int, int], None] | None = None) -> np.ndarray:
        """Where the polish starts: the local solve from the box centre when it looks
        sound, else the better (robust cost) of it and DIRECT's."""
        n = len(self.box.names)
        if not self.settings.local_start:
            self.used_direct = True
            self._stage("DIRECT")
            return self.direct(progress)
        local, converged = self._local(np.zeros(n), None, "soft_l1")
        if converged and self._sound(local):
            return local
        self.used_direct = True
        self._stage("DIRECT")
        found, _ = self._local(self.direct(progress), None, "soft_l1")
        scale = self.settings.robust_scale
        value = {
            k: _soft_l1(self.cost.residuals(self.box.params(x)), scale)
            for k, x in (("local", local), ("direct", found))
        }
        return local if value["local"] <= value["direct"] else found

    def _sound(self, x: np.ndarray) -> bool:
        """Inside the box and few pairs beyond the trimming quantile of the robust noise."""
        if np.any(np.abs(x) > 0.98):
            return False
        saved = self.cost
        self.cost = replace(saved)  # its noise estimated here and forgotten
        try:
            self._estimate_noise(x, np.ones(len(self.cost.pairs), dtype=bool))
            outliers = 1.0 - float(np.mean(self._inliers(x)))
        finally:
            self.cost = saved
        return outliers <= self.settings.max_start_outliers

    def polish(self, x0: np.ndarray, mask: np.ndarray | None, loss: str) -> np.ndarray:
        return self._local(x0, mask, loss)[0]

    def _local(
        self, x0: np.ndarray, mask: np.ndarray | None, loss: str
    ) -> tuple[np.ndarray, bool]:
        def fun(x: np.ndarray) -> np.ndarray:
            r = self._residuals(x, mask).ravel()
            self._record(float(np.sum(r**2)))
            return r

        res = least_squares(
            fun,
            np.clip(x0, -1.0, 1.0),
            bounds=(-np.ones_like(x0), np.ones_like(x0)),
            loss=loss,
            f_scale=self.settings.robust_scale,
            x_scale=1.0,
            method="trf",
        )
        return res.x, bool(res.status > 0)

    def _estimate_noise(self, x: np.ndarray, mask: np.ndarray) -> None:
        """Set the cost's noise sigmas from the robust spread of the inlier errors (a cost
        of several lasers sets each laser's own)."""
        if hasattr(self.cost, "estimate_noise"):
            self.cost.estimate_noise(self.box.params(x), mask)
            return
        err = self.cost.pair_errors(self.box.params(x))[mask]
        self.cost.sigma_position = _robust_sigma(err[:, :2].ravel(), MIN_POSITION)
        self.cost.sigma_heading = _robust_sigma(err[:, 2], MIN_HEADING)
        if hasattr(self.cost, "weigh"):  # each pair's own whitening, from its match
            self.cost.weigh(self.box.params(x), mask)

    def _inliers(self, x: np.ndarray) -> np.ndarray:
        r = self.cost.residuals(self.box.params(x))
        limit = chi2_quantile(self.settings.trim_probability, r.shape[1])
        return np.sum(r**2, axis=1) < limit

    def run(
        self, progress: Callable[[int, int], None] | None = None, start: np.ndarray | None = None
    ) -> Solution:
        """A start (see :meth:`start`; given when one in the basin is known), polish, noise,
        trimming."""
        n_pairs = len(self.cost.pairs)
        if start is None:
            self._stage("local start")
            x = self.start(progress)
        else:
            x = np.asarray(start, dtype=float)
        mask = np.ones(n_pairs, dtype=bool)
        self._stage("polish")
        x = self.polish(x, None, "soft_l1")
        for _ in range(self.settings.noise_rounds):
            self._estimate_noise(x, mask)
            mask = self._inliers(x)
            if self._too_few(mask, x):
                return self._solution(x, mask, np.zeros((0, len(x))))
            x = self.polish(x, mask, "linear")
        self._estimate_noise(x, mask)
        mask = self._inliers(x)
        if self._too_few(mask, x):
            return self._solution(x, mask, np.zeros((0, len(x))))
        x = self.polish(x, mask, "linear")
        return self._solution(x, mask, self._jacobian(x, mask))

    @staticmethod
    def _too_few(mask: np.ndarray, x: np.ndarray) -> bool:
        """Fewer inlier pairs than parameters: nothing left to polish (the caller says why)."""
        return int(mask.sum()) <= len(x)

    def _solution(self, x: np.ndarray, mask: np.ndarray, jac: np.ndarray) -> Solution:
        residuals = self.cost.residuals(self.box.params(x))[mask]
        return Solution(
            x,
            mask,
            jac,
            residuals,
            self.evaluations,
            self.history,
            self.points,
            self.stages,
            sigma_position=self.cost.sigma_position,
            sigma_heading=self.cost.sigma_heading,
        )

    def _jacobian(self, x: np.ndarray, mask: np.ndarray, step: float = 1e-6) -> np.ndarray:
        """Central-difference Jacobian of the inlier residuals in scaled coordinates."""
        cols = []
        for k in range(len(x)):
            dx = np.zeros_like(x)
            dx[k] = step
            plus = self.cost.residuals(self.box.params(x + dx))[mask].ravel()
            minus = self.cost.residuals(self.box.params(x - dx))[mask].ravel()
            cols.append((plus - minus) / (2 * step))
        return np.column_stack(cols)
