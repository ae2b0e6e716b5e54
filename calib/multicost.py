"""The cost of several lasers over one set of kinematic parameters: each laser's PairCost
under its own parameters (``front.laser_x`` seen as ``laser_x``), residuals stacked, each
laser whitened by its own noise (a poor laser's pairs are judged against its own spread);
then the cross-laser terms in use (``calib.crosscost``), each whitened by its own noise."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace

import numpy as np

from calib.cost import MIN_HEADING, MIN_POSITION, PairCost
from calib.crosscost import CrossCost
from contract.params import laser_view


def _robust_sigma(values: np.ndarray, floor: float) -> float:
    mad = np.median(np.abs(values - np.median(values))) if values.size else 0.0
    return max(1.4826 * float(mad), floor)


@dataclass
class LasersCost:
    """Stacks the PairCosts of ``names`` (one per laser, in order), then the rows of the
    ``cross`` terms; duck-types PairCost for the optimiser (``residuals``, ``pairs``: one
    row per residual row, noise). ``pair_errors``, ``laser_motion`` and ``position_cost``
    are the lasers' pairs' alone (the report's and the summary's)."""

    names: tuple[str, ...]
    parts: list[PairCost]
    sigma_position: float = 0.002  # the median of the lasers' (for reports)
    sigma_heading: float = 0.001
    use_heading: bool = True
    cross: list[CrossCost] = field(default_factory=list)
    counts: list[int] = field(init=False)

    def __post_init__(self) -> None:
        self.parts = [replace(c) for c in self.parts]  # a copy's noise is its own
        self.cross = [replace(c) for c in self.cross]
        self.counts = [len(c.pairs) for c in self.parts]

    @property
    def n_pairs(self) -> int:
        """The lasers' pairs (the rows before the cross terms')."""
        return sum(self.counts)

    @property
    def pairs(self) -> np.ndarray:
        """One row per residual row: each laser's pairs (key indices), then each cross
        term's rows (-1, -1)."""
        rows = [c.pairs for c in self.parts]
        rows += [np.full((len(c), 2), -1, dtype=int) for c in self.cross]
        return np.vstack(rows)

    @property
    def laser_motion(self) -> np.ndarray:
        return np.vstack([c.laser_motion for c in self.parts])

    def split(self, rows: np.ndarray) -> dict[str, np.ndarray]:
        """Per-pair rows (stacked in laser order) by laser."""
        edges = np.cumsum([0, *self.counts])
        return {n: rows[edges[k]:edges[k + 1]] for k, n in enumerate(self.names)}

    def cross_rows(self, rows: np.ndarray) -> list[np.ndarray]:
        """Per-row values (all rows stacked) of each cross term, in order."""
        edges = np.cumsum([self.n_pairs, *(len(c) for c in self.cross)])
        return [rows[edges[k]:edges[k + 1]] for k in range(len(self.cross))]

    def displacements(self, params: Mapping[str, float]) -> tuple[np.ndarray, np.ndarray]:
        both = [c.displacements(laser_view(params, n)) for n, c in zip(self.names, self.parts,
                                                                   strict=True)]
        return np.vstack([o for o, _ in both]), np.vstack([la for _, la in both])

    def pair_errors(self, params: Mapping[str, float]) -> np.ndarray:
        return np.vstack([
            c.pair_errors(laser_view(params, n))
            for n, c in zip(self.names, self.parts, strict=True)
        ])

    def residuals(self, params: Mapping[str, float]) -> np.ndarray:
        own = [c.residuals(laser_view(params, n)) for n, c in zip(self.names, self.parts,
                                                              strict=True)]
        return np.vstack(own + [c.residuals(params) for c in self.cross])

    def position_cost(self, params: Mapping[str, float]) -> float:
        err = self.pair_errors(params)
        return float(np.sum(err[:, :2] ** 2))

    def estimate_noise(self, params: Mapping[str, float], mask: np.ndarray) -> None:
        """Each laser's noise, and each cross term's, from the robust spread of its own
        inlier errors."""
        masks = self.split(mask)
        for n, c in zip(self.names, self.parts, strict=True):
            err = c.pair_errors(laser_view(params, n))[masks[n]]
            c.sigma_position = _robust_sigma(err[:, :2].ravel(), MIN_POSITION)
            c.sigma_heading = _robust_sigma(err[:, 2], MIN_HEADING)
        for x, rows in zip(self.cross, self.cross_rows(mask), strict=True):
            err = x.pair_errors(params)[rows]
            x.sigma_position = _robust_sigma(err[:, :2].ravel(), MIN_POSITION)
            x.sigma_heading = _robust_sigma(err[:, 2], MIN_HEADING)
        self.sigma_position = float(np.median([c.sigma_position for c in self.parts]))
        self.sigma_heading = float(np.median([c.sigma_heading for c in self.parts]))
