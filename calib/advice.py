"""Advice for people: what in the initial guess looks wrong, and what to know about a
solution. Text only; the pipeline decides, this module words it."""

from __future__ import annotations

import math

import numpy as np

from calib.cost import PairCost
from calib.solve import Box, Solution
from calib.uncertainty import EDGE, Uncertainty
from contract.params import is_angle

DISAGREE_POSITION = 0.05  # robust position noise / median pair travel
DISAGREE_HEADING = math.radians(1.0)  # robust heading noise, rad per pair


def disagree(cost: PairCost, solution: Solution) -> bool:
    """Whether odometry and laser motions disagree far beyond any sensor noise at the
    solution (its robust pair noise against the pairs' travel)."""
    step = float(np.median(np.hypot(cost.laser_motion[:, 0], cost.laser_motion[:, 1])))
    return (
        solution.sigma_position > DISAGREE_POSITION * max(step, 1e-3)
        or solution.sigma_heading > DISAGREE_HEADING
    )


def guess_hints(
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


def warnings(unc: Uncertainty, solution: Solution, n_pairs: int) -> list[str]:
    """What a person should know about a solution: edges, clocks, outliers, residuals."""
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
