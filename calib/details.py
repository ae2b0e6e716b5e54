"""What a report plots and the result JSON summarises: the arrays of one calibration."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from calib.cost import PairCost
from calib.multicost import LasersCost
from calib.odometry import Odometry
from calib.solve import Box

if TYPE_CHECKING:
    from calib.solve import Solution
    from calib.uncertainty import Uncertainty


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
    inlier_cost: PairCost | LasersCost | None = None  # the summary's cost: final inliers
    box: Box | None = None
    solution: Solution | None = None  # the last pass's (the uncertainty's input)


def solution_fields(
    cost: PairCost | LasersCost, solution: Solution, unc: Uncertainty,
    initial: dict[str, float], final: dict[str, float],
) -> dict[str, Any]:
    """The Details fields every pipeline fills alike: the pair errors before and after, the
    inliers, the cost history, the observability and the pair noise."""
    return {
        "errors_before": cost.pair_errors(initial),
        "errors_after": cost.pair_errors(final),
        "inliers": solution.inliers,
        "history": np.asarray(solution.history),
        "singular_values": unc.singular_values,
        "estimated": tuple(unc.std),
        "sigma_position": solution.sigma_position,
        "sigma_heading": solution.sigma_heading,
    }
