"""One window's calibration result judged against the calibration in force.

``z`` per estimated parameter is (estimate - in force) / combined sigma (the window's and
the in-force calibration's sigma in quadrature; the robot file's ``[initial]`` has none).
The verdict:
- ``insufficient``: the calibration failed, a parameter is unobservable, or too many pairs
  were rejected (people everywhere, slip) - nothing can be said;
- ``drift``: some parameter has |z| > ``z_threshold`` and |change| > its minimum change,
  or the change of all judged parameters together is beyond ``z_threshold`` under their
  full combined covariance (``z_joint``, the one-parameter z of the same tail probability
  of the Mahalanobis distance) and some parameter's |change| > its minimum change;
- ``consistent`` otherwise.
The full covariance (the result JSON's ``covariance``, the window's plus the calibration in
force's, or its sigma squared where it has none) sees what the diagonal misses: a change
along a combination the data pin down tightly (the two wheel radii moving apart, say)
while each parameter alone stays within its wide, correlated sigma.
On simulated ordinary driving a window's sigma is honest: 2 sigma holds the truth in 89-98 %
of windows, and the largest of 1,461 windows' |z| is 6.4, while a person walked with the
robot (bench/window_coverage.py, docs/benchmarks.md). The z threshold of about ten, two
agreeing windows and the physical minimum change on top are margins for what a simulation
lacks (wheel slip, real rooms, people) and for the thousands of windows judged a day.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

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
    z_joint: float | None = None  # all judged parameters together (None: no covariance)


def covariance_of(
    result: Mapping[str, Any] | None, names: list[str]
) -> tuple[list[str], np.ndarray] | None:
    """Those of ``names`` that a result JSON's ``covariance`` has, and its matrix over them
    (SI); None where it has none of them or is malformed."""
    cov = (result or {}).get("covariance") or {}
    estimated = list(cov.get("estimated") or [])
    try:
        m = np.asarray(cov.get("matrix"), dtype=float)
    except (TypeError, ValueError):
        return None
    if m.shape != (len(estimated), len(estimated)) or not np.isfinite(m).all():
        return None
    kept = [n for n in names if n in estimated]
    if not kept:
        return None
    index = [estimated.index(n) for n in kept]
    return kept, m[np.ix_(index, index)]


def joint_z(delta: np.ndarray, covariance: np.ndarray) -> float | None:
    """The change ``delta`` under ``covariance`` as one z: the two-sided normal z with the
    tail probability of its Mahalanobis distance squared (chi-square, one degree a
    direction the covariance constrains); a one-parameter change gives |delta| / sigma.
    None: the covariance constrains nothing."""
    from scipy.stats import chi2, norm

    values, vectors = np.linalg.eigh(0.5 * (covariance + covariance.T))
    keep = values > 1e-12 * max(float(values.max()), 0.0)
    if not keep.any():
        return None
    projected = vectors[:, keep].T @ delta
    d2 = float(np.sum(projected**2 / values[keep]))
    k = int(keep.sum())
    log_tail = float(chi2.logsf(d2, k))
    if not math.isfinite(log_tail):  # beyond double precision: the tail's leading terms
        log_tail = -0.5 * d2 + (0.5 * k - 1.0) * math.log(0.5 * d2) - math.lgamma(0.5 * k)
    if log_tail > -700:
        return float(norm.isf(0.5 * math.exp(log_tail)))
    return math.sqrt(2.0 * (math.log(2.0) - log_tail))  # the normal tail's asymptote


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
    in_force_result: Mapping[str, Any] | None = None,
) -> Judgement:
    """The verdict of one window's result (the result JSON of ``selfcal calibrate``);
    ``in_force_result``: the calibration in force's own result JSON, for its covariance."""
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
    window = covariance_of(result, list(z))
    together, names = None, list(z)
    if window is not None:
        names, cov = window
        held = covariance_of(in_force_result, names)
        if held is not None and held[0] == names:
            cov = cov + held[1]
        else:
            cov = cov + np.diag([float(in_force_sigma.get(n) or 0.0) ** 2 for n in names])
        together = joint_z(np.array([change[n] for n in names]), cov)
    if together is not None and together > section.z_threshold and not drifted:
        big = [n for n in names if abs(change[n]) > section.change_needed(n, is_angle(n))]
        if big:
            drifted = big
            notes = [f"together {together:.1f} sigma (full covariance): "
                     + ", ".join(f"{n} moved {_show(n, change[n])} ({z[n]:+.1f} sigma alone)"
                                 for n in big)]
    if drifted:
        return Judgement(DRIFT, z, change, tuple(drifted), tuple(notes), together)
    return Judgement(CONSISTENT, z, change, z_joint=together)
