"""Quality gates: whether a calibration result may be applied, with a reason per failure.

Each gate reads the result JSON of ``selfcal calibrate`` (SI units, radians) and, for the
plausibility gate, the calibration in force. A result is applied only when every gate
passes; the reasons go into the history entry either way.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from contract.jsonsafe import finite_number
from contract.params import human_unit
from contract.sections import GatesSection  # [agent.gates], validated at load

__all__ = ["evaluate"]


def _show(name: str, value: float) -> str:
    factor, unit = human_unit(name)
    return f"{value * factor:.4g} {unit}".rstrip()


def _numbers(value: Any, what: str, allow_none: bool) -> list[str]:
    if not isinstance(value, Mapping):
        return [f"{what} is not a table"]
    return [f"{what}.{name} is {v!r}, not a finite number" for name, v in value.items()
            if not (finite_number(v) or (allow_none and v is None))]


def well_formed(result: Any) -> list[str]:
    """What makes a result JSON unfit for the gates at all (a damaged worker file, a bug):
    they read its parameters and sigmas as finite numbers, its counts as integers."""
    if not isinstance(result, Mapping):
        return ["not a JSON object"]
    out = _numbers(result.get("parameters"), "parameters", allow_none=False)
    out += _numbers(result.get("uncertainty") or {}, "uncertainty", allow_none=True)
    out += _numbers(result.get("cost") or {}, "cost", allow_none=True)
    for key in ("pairs", "rejected_pairs"):
        v = result.get(key, 0)
        if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v < 2**53:
            out.append(f"{key} is {v!r}, not a count")
    for key in ("unobservable", "at_edge"):
        v = result.get(key) or []
        if not isinstance(v, list) or not all(isinstance(n, str) for n in v):
            out.append(f"{key} is {v!r}, not a list of names")
    return out


def gate_observable(result: Mapping[str, Any], limits: GatesSection) -> list[str]:
    bad = list(result.get("unobservable") or [])
    if not result.get("observable", False) and not bad:
        bad = ["(unspecified)"]
    return [f"unobservable: {', '.join(bad)}"] if bad else []


def gate_edge(result: Mapping[str, Any], limits: GatesSection) -> list[str]:
    return [
        f"{name} ended at the edge of its search box (initial guess or bounds wrong?)"
        for name in result.get("at_edge") or []
    ]


def gate_sigma(result: Mapping[str, Any], limits: GatesSection) -> list[str]:
    out = []
    sigmas = result.get("uncertainty") or {}
    for name, limit in limits.max_sigma.items():
        sigma = sigmas.get(name)
        if sigma is None:
            continue  # not estimated
        if not math.isfinite(sigma) or sigma > limit:
            out.append(f"{name} sigma {_show(name, sigma)} exceeds its limit {_show(name, limit)}")
    return out


def gate_cost(result: Mapping[str, Any], limits: GatesSection) -> list[str]:
    cost = result.get("cost") or {}
    before, after = cost.get("initial"), cost.get("final")
    if before is None or after is None or not (math.isfinite(before) and math.isfinite(after)):
        return ["cost not available"]
    if after > (1.0 - limits.min_cost_reduction) * before:
        return [f"cost not reduced enough: {before:.4g} -> {after:.4g}"]
    return []


def gate_rejected(result: Mapping[str, Any], limits: GatesSection) -> list[str]:
    used, rejected = int(result.get("pairs", 0)), int(result.get("rejected_pairs", 0))
    total = used + rejected
    if total == 0:
        return ["no pairs"]
    if rejected / total > limits.max_rejected_fraction:
        return [
            f"{rejected} of {total} pairs rejected "
            f"(limit {limits.max_rejected_fraction:.0%}): people, slip or clock trouble"
        ]
    return []


def gate_jump(
    result: Mapping[str, Any], current: Mapping[str, Any] | None, limits: GatesSection
) -> list[str]:
    """A change of many combined sigma from the calibration in force needs a clear cost gain."""
    if current is None:
        return []
    cost = result.get("cost") or {}
    before, after = cost.get("initial") or 0.0, cost.get("final") or 0.0
    gain = 1.0 - after / before if before > 0 else 0.0
    if gain >= limits.min_cost_gain_for_jump:
        return []
    out = []
    new, old = result.get("parameters") or {}, current.get("parameters") or {}
    sig_new, sig_old = result.get("uncertainty") or {}, current.get("uncertainty") or {}
    for name, value in new.items():
        s_new = sig_new.get(name)
        if s_new is None or name not in old:
            continue
        s_old = sig_old.get(name) or 0.0
        combined = math.hypot(s_new, s_old)
        if combined <= 0:
            continue
        jump = abs(value - old[name]) / combined
        if jump > limits.max_jump_sigma:
            out.append(
                f"{name} moved {_show(name, value - old[name])} ({jump:.1f} sigma) from the "
                f"calibration in force with only {gain:.0%} cost gain"
            )
    return out


def evaluate(
    result: Mapping[str, Any], current: Mapping[str, Any] | None, limits: GatesSection
) -> list[str]:
    """Every gate's reasons to refuse ``result``; empty when it may be applied. A result
    that is not well formed is refused for that alone."""
    malformed = well_formed(result)
    if malformed:
        return [f"malformed result: {'; '.join(malformed)}"]
    reasons: list[str] = []
    for gate in (gate_observable, gate_edge, gate_sigma, gate_cost, gate_rejected):
        reasons += gate(result, limits)
    reasons += gate_jump(result, current, limits)
    return reasons
