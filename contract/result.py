"""A calibration result, as the engine returns it and other tools read it (JSON).

``Result.to_json`` is the result file's contract (``selfcal calibrate --output``, the
agent's history). ``DropReason`` names why a pair of key instants was not used: values,
counted in ``dropped_pairs``, never parsed back from messages.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from enum import StrEnum
from typing import Any


class DropReason(StrEnum):
    """Why a pair was not used (the keys of ``dropped_pairs``, in this order)."""

    ACROSS_GAP = "across_gap"  # not made: it would span a gap in the log
    TOO_FEW_POINTS = "too_few_points"  # the scan match had too few points
    OVERLAP = "overlap"  # the matched scans overlap too little
    RMSE = "rmse"  # the match's residual is too large
    OUTLIER = "outlier"  # trimmed by the solver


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
    keys: dict[str, Any] = field(default_factory=dict)  # the key spacing used and how it was chosen
    dropped_pairs: dict[str, int] = field(default_factory=dict)  # pairs not used, by reason
    covariance: list[list[float]] = field(default_factory=list)  # of the estimated, SI
    # [lasers]: per laser, its pairs used and rejected, noise, observability and why
    lasers: dict[str, dict[str, Any]] = field(default_factory=dict)
    # [lasers]: whether scans of two lasers were matched against each other (the JSON's
    # ``cross_laser_matching``); None: the first version's "not used"
    cross_laser: dict[str, Any] | None = None
    details: Any = None  # calib.calibrate.Details: arrays for plots, not serialised

    def with_reading(self, read_s: float, elapsed_s: float) -> Result:
        """The same result timed as its user waited for it: log reading first, then the
        whole run (``elapsed_s`` from before the log was read)."""
        return replace(self, timing={"read_s": read_s, **self.timing}, elapsed_s=elapsed_s)

    def to_json(self) -> dict[str, Any]:
        out = self._json()
        if self.lasers:  # several lasers: each its breakdown, and the cross matching
            out["lasers"] = self.lasers
            out["cross_laser_matching"] = self.cross_laser or {
                "used": False,
                "pairs": 0,
                "reason": "each laser's scans were matched with its own",
                "why": "each laser's scans were matched with its own",
            }
        return out

    def _json(self) -> dict[str, Any]:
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

