"""The robot file's parameter tables: ``[initial]``, ``[bounds]`` and
``[agent.gates.max_sigma]``, whose keys are a model's parameters (``name`` in SI, or
``name_deg`` for an angle in degrees), checked against ``contract.params``."""

from __future__ import annotations

import math
from typing import Any

from contract.params import ModelParams
from contract.schema import KeyPath, Problems, where

FULL_TURN = 2.0 * math.pi


def _number(value: Any, positive: bool) -> str | None:
    """Why ``value`` is not a finite number (positive, if asked), or None."""
    got = f", got {value!r}"
    if isinstance(value, bool) or not isinstance(value, int | float):
        return f"must be a number{got}"
    if not math.isfinite(value):
        return f"must be finite{got}"
    if positive and not value > 0.0:
        return f"must be > 0{got}"
    return None


def angles(
    problems: Problems,
    warnings: list[str],
    path: KeyPath,
    given: dict[str, Any],
    model: ModelParams,
    *,
    positive_only: bool = False,
) -> dict[str, float]:
    """``name`` / ``name_deg`` keys of ``model``'s parameters, in SI and radians."""
    infos = {p.name: p for p in model.all_parameters()}
    out: dict[str, float] = {}
    for key, raw in given.items():
        name = key.removesuffix("_deg")
        is_deg = key.endswith("_deg")
        info = infos.get(name)
        if info is None:
            problems.add(
                path,
                f"unknown key {key!r} for model {model.name}; known: "
                f"{[p.name + ('_deg' if p.angle else '') for p in infos.values()]}",
            )
            continue
        if is_deg and not info.angle:
            problems.add(path, f"{key}: {name} is not an angle; drop '_deg'")
            continue
        if name in out:
            problems.add(path, f"{name} is given twice (with and without _deg)")
            continue
        error = _number(raw, positive_only)
        if error is not None:
            problems.add(path, f"{key} {error}")
            continue
        value = math.radians(raw) if is_deg else float(raw)
        if info.angle and abs(value) > FULL_TURN:
            if is_deg:
                warnings.append(f"{where(path)} {key} = {raw!r} is more than a full turn")
            else:
                warnings.append(
                    f"{where(path)} {key} = {raw!r} rad is more than a full turn: "
                    f"degrees? write {name}_deg = {raw!r}"
                )
        out[name] = value
    return out


def initial_and_bounds(
    problems: Problems,
    warnings: list[str],
    given_t: dict[str, Any] | None,
    bounds_t: dict[str, Any] | None,
    model: ModelParams,
    *,
    has_initial: bool,
) -> tuple[dict[str, float], dict[str, float]]:
    """The initial guess of every parameter (given, else the model's default) and the
    search box's half-widths (0: held fixed), both SI."""
    infos = {p.name: p for p in model.all_parameters()}
    given = angles(problems, warnings, ("initial",), given_t or {}, model)
    bounds = angles(problems, warnings, ("bounds",), bounds_t or {}, model)
    named = {k.removesuffix("_deg") for k in given_t or {}}
    initial: dict[str, float] = {}
    for name, info in infos.items():
        if name in given:
            initial[name] = given[name]
        elif info.default is not None:
            initial[name] = info.default
        elif name not in named and given_t is not None and has_initial:
            problems.add(
                ("initial",),
                f"{name}{'_deg' if info.angle else ''} is required for model {model.name}",
            )
            continue
        else:
            continue  # given but bad: already a problem
        if info.positive and initial[name] <= 0.0:
            problems.add(("initial",), f"{name} must be > 0, got {initial[name]!r}")
    for name, half in bounds.items():
        _bound(problems, name, half, initial, given, model)
    return initial, {n: bounds.get(n, 0.0) for n in initial}


def _bound(
    problems: Problems,
    name: str,
    half: float,
    initial: dict[str, float],
    given: dict[str, float],
    model: ModelParams,
) -> None:
    """Note what is wrong with one half-width of the search box."""
    info = {p.name: p for p in model.all_parameters()}[name]
    if half < 0.0:
        problems.add(("bounds",), f"{name} must be >= 0 (a half-width), got {half!r}")
        return
    if name not in given and half > 0.0:
        if name in initial:  # has a default
            problems.add(
                ("bounds",),
                f"{name} is bounded but has no value in [initial]; give both to estimate it",
            )
        return
    if name not in initial:
        return
    if info.positive and initial[name] > 0.0 and initial[name] - half <= 0.0:
        problems.add(
            ("bounds",), f"{name}: the box {initial[name]} +- {half} reaches zero or below"
        )
    if info.angle and half >= math.pi / 2:
        problems.add(("bounds",), f"{name}: a half-width of 90 deg or more is no box")
