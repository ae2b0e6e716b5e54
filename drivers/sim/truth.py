"""Compare a calibration with the simulator's ground truth."""

from __future__ import annotations

import json
import math
from pathlib import Path

from contract.params import base_name, human_unit

# The accuracy selfcal promises on the simulated manoeuvre (issue 2), SI and rad.
TOLERANCE = {
    "wheel_diameter": 0.0002,
    "wheel_radius_left": 0.0001,
    "wheel_radius_right": 0.0001,
    "wheelbase": 0.002,
    "wheel_separation": 0.002,
    "steering_offset": math.radians(0.05),
    "laser_x": 0.003,
    "laser_y": 0.003,
    "laser_yaw": math.radians(0.1),
    "time_offset": 0.010,
    # The steering geometries of issue 13, in the same class: 0.1 mm of radius, 2 mm of
    # length, 0.05 deg of offset; a scale of 0.1% (0.05 deg at 50 deg of steering) and a
    # lateral scale of 0.2% (its excitation, the sway, is a third of the travel).
    "steering_scale": 0.001,
    "steering_offset_forward": math.radians(0.05),
    "steering_offset_reverse": math.radians(0.05),
    "effective_track": 0.002,
    "wheel_radius": 0.0001,
    "half_length_plus_width": 0.002,
    "lateral_scale": 0.002,
}


def load_truth(path: str | Path) -> dict[str, float]:
    return json.loads(Path(path).read_text(encoding="utf-8"))["true"]


def errors(estimate: dict[str, float], truth: dict[str, float], estimated: list[str]) -> dict:
    """Estimate minus truth for each estimated parameter."""
    return {n: estimate[n] - truth[n] for n in estimated if n in truth}


def within_tolerance(errs: dict[str, float]) -> dict[str, bool]:
    return {n: abs(e) <= tolerance(n) for n, e in errs.items()}


def tolerance(name: str) -> float:
    """The tolerance of a parameter (a laser's ``front.laser_x``: that of ``laser_x``)."""
    return TOLERANCE.get(base_name(name), math.inf)


def table(errs: dict[str, float]) -> str:
    """Errors in human units beside the tolerance."""
    rows = [f"{'parameter':20s} {'error':>12s} {'tolerance':>12s}"]
    for name, e in errs.items():
        f, unit = human_unit(name)
        tol = tolerance(name) * f
        mark = "ok" if abs(e) * f <= tol else "OUT"
        rows.append(f"{name:20s} {e * f:+9.4f} {unit:3s} {tol:8.3f} {unit:3s} {mark}")
    return "\n".join(rows)
