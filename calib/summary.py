"""The short summary a person reads after a calibration: each parameter before and after,
in human units (degrees, mm, ms), its 1-sigma, and the warnings."""

from __future__ import annotations

from typing import Any

from contract.params import human_unit, laser_of
from contract.result import Result

DECIMALS = {"deg": 3, "ms": 2, "mm": 2, "": 5}


def display(name: str, value: float | None) -> str:
    """A parameter in human units: degrees for angles, mm for lengths, ms for time."""
    if value is None:
        return "-"
    factor, unit = human_unit(name)
    return f"{value * factor:.{DECIMALS[unit]}f} {unit}".rstrip()


def summary(result: Result) -> str:
    """The result in lines for a terminal."""
    lines = [
        f"robot {result.robot} ({result.model}): {result.pairs} pairs used, "
        f"{result.rejected_pairs} rejected, {result.evaluations} evaluations, "
        f"{result.elapsed_s:.1f} s",
        f"cost (sum of squared position errors) {result.cost_initial:.4g} -> "
        f"{result.cost_final:.4g} m^2",
        f"{'parameter':20s} {'initial':>14s} {'calibrated':>14s} {'1-sigma':>12s}",
    ]
    own = [n for n in result.parameters if laser_of(n) is None]
    lines += [_row(result, name) for name in own]
    for laser, info in result.lasers.items():  # several lasers: a block each
        state = "" if info["observable"] else (
            f"; UNOBSERVABLE: {info['reason']}" if info["reason"] else "; UNOBSERVABLE"
        )
        lines.append(
            f"laser {laser} ({info['topic']}, frame {info['frame_id']}): {info['pairs']} pairs "
            f"used, {info['rejected_pairs']} rejected{state}"
        )
        lines += [_row(result, n, info["unobservable"]) for n in result.parameters
                  if laser_of(n) == laser]
    if result.lasers:
        lines.append(cross_line(result.cross_laser or {
            "used": False, "reason": "each laser matched with its own scans"
        }))
    if not result.observable:
        lines.append(f"NOT OBSERVABLE: {', '.join(result.unobservable)}")
    lines += [f"warning: {w}" for w in result.warnings]
    return "\n".join(lines)


def _row(result: Result, name: str, unobservable: list[str] | tuple[str, ...] = ()) -> str:
    """One parameter's line: initial, calibrated and 1-sigma (or why it has none)."""
    value, sd = result.parameters[name], result.uncertainty.get(name)
    if sd is None and value == result.initial[name]:
        why = "(unobservable)" if name in unobservable else "(fixed)"
        return f"{name:20s} {display(name, value):>14s} {why:>14s}"
    return (
        f"{name:20s} {display(name, result.initial[name]):>14s} "
        f"{display(name, value):>14s} {display(name, sd):>12s}"
    )


def cross_line(cross: dict[str, Any]) -> str:
    """The summary's one line."""
    if cross.get("used"):
        return f"cross-laser matching: used, {cross['pairs']} matches ({cross['reason']})"
    return f"cross-laser matching: not used ({cross.get('reason') or cross.get('why', '')})"
