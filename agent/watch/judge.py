"""One window's calibration result judged against the calibration in force.

``z`` per estimated parameter is (estimate - in force) / combined sigma (the window's and
the in-force calibration's sigma in quadrature; the robot file's ``[initial]`` has none).
The verdict:
- ``insufficient``: the calibration failed, a parameter is unobservable, or too many pairs
  were rejected (people everywhere, slip) - nothing can be said;
- ``drift``: some parameter has |z| > ``z_threshold`` and |change| > its minimum change;
- ``consistent`` otherwise.
The engine's sigma can be optimistic (a few times too small on ordinary driving), hence a
z threshold of about ten and a physical minimum change on top.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from agent.states import WatchVerdict
from contract.params import human_unit, is_angle
from contract.watch import WatchSection

CONSISTENT, DRIFT, INSUFFICIENT = (
    WatchVerdict.CONSISTENT, WatchVerdict.DRIFT, WatchVerdict.INSUFFICIENT
)


@dataclass(frozen=True)
class Judgement:
    """A window's verdict, its z and change per estimated parameter, the drifted ones."""

    verdict: str
    z: dict[str, float] = field(default_factory=dict)
    change: dict[str, float] = field(default_factory=dict)  # estimate - in force (SI)
    drifted: tuple[str, ...] = ()
    reasons: tuple[str, ...] = ()


def _show(name: str, value: float) -> str:
    factor, unit = human_unit(name)
    return f"{value * factor:+.3g} {unit}".rstrip()


def refusals(result: Mapping[str, Any], max_rejected_fraction: float) -> list[str]:
    """Why a window's result says nothing about drift (empty: it can be judged)."""
    if result.get("error"):
        return [str(result["error"])]
    out = []
    bad = list(result.get("unobservable") or [])
    if bad or not result.get("observable", False):
        out.append(f"unobservable: {', '.join(bad) or '(unspecified)'}")
    used, rejected = int(result.get("pairs", 0) or 0), int(result.get("rejected_pairs", 0) or 0)
    if used + rejected == 0:
        out.append("no pairs")
    elif rejected / (used + rejected) > max_rejected_fraction:
        out.append(f"{rejected} of {used + rejected} pairs rejected: people, slip or clock trouble")
    if not result.get("parameters"):
        out.append("no estimate")
    return out


def judge(
    result: Mapping[str, Any],
    in_force: Mapping[str, float],
    in_force_sigma: Mapping[str, float],
    section: WatchSection,
    max_rejected_fraction: float = 0.3,
) -> Judgement:
    """The verdict of one window's result (the result JSON of ``selfcal calibrate``)."""
    reasons = refusals(result, max_rejected_fraction)
    if reasons:
        return Judgement(INSUFFICIENT, reasons=tuple(reasons))
    estimate = result.get("parameters") or {}
    sigma = result.get("uncertainty") or {}
    z: dict[str, float] = {}
    change: dict[str, float] = {}
    drifted, notes = [], []
    for name, s_est in sigma.items():
        if name not in estimate or name not in in_force or s_est is None:
            continue
        combined = math.hypot(float(s_est), float(in_force_sigma.get(name) or 0.0))
        delta = float(estimate[name]) - float(in_force[name])
        if not (combined > 0 and math.isfinite(combined)):
            continue
        z[name], change[name] = delta / combined, delta
        needed = section.change_needed(name, is_angle(name))
        if abs(z[name]) > section.z_threshold and abs(delta) > needed:
            drifted.append(name)
            notes.append(f"{name} moved {_show(name, delta)} ({z[name]:+.1f} sigma)")
    if not z:
        return Judgement(INSUFFICIENT, reasons=("no parameter with a sigma to judge",))
    if drifted:
        return Judgement(DRIFT, z, change, tuple(drifted), tuple(notes))
    return Judgement(CONSISTENT, z, change)
