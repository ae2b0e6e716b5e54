"""A small declarative checker for TOML tables: each key's type, range and default.

Every problem is one line in the robot file's style, ``[section.sub] key must ...``,
appended to a ``Problems`` list, so that one load reports every bad key at once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

REQUIRED = object()  # a Key default: the key must be given


def where(path: tuple[str, ...]) -> str:
    """``("can", "wheel")`` -> ``"[can.wheel]"``."""
    return "[" + ".".join(path) + "]"


class Problems(list[str]):
    """The messages of one load, in file order."""

    def add(self, path: tuple[str, ...], text: str) -> None:
        self.append(f"{where(path)} {text}")


@dataclass(frozen=True)
class Key:
    """One key: its kind (number, integer, string, bool, strings) and its constraints."""

    kind: str
    default: Any = REQUIRED
    gt: float | None = None
    ge: float | None = None
    le: float | None = None
    choices: tuple[Any, ...] | None = None
    nonzero: bool = False
    empty_is_none: bool = False  # "" switches an optional string off (None)
    hint: str = ""  # shown when a required key is missing

    def check(self, value: Any) -> tuple[Any, str | None]:
        """The value as stored, or an error text starting with "must"."""
        if self.empty_is_none and value == "":
            return None, None
        got = f", got {value!r}"
        if self.kind in ("number", "integer"):
            if isinstance(value, bool) or not isinstance(value, int | float):
                return None, f"must be a number{got}" if self.kind == "number" else (
                    f"must be an integer{got}"
                )
            if self.kind == "integer" and not isinstance(value, int):
                return None, f"must be an integer{got}"
            if not math.isfinite(value):
                return None, f"must be finite{got}"
            if self.gt is not None and not value > self.gt:
                return None, f"must be > {self.gt:g}{got}"
            if self.ge is not None and self.le is not None and not self.ge <= value <= self.le:
                return None, f"must be in {self.ge:g}..{self.le:g}{got}"
            if self.ge is not None and not value >= self.ge:
                return None, f"must be >= {self.ge:g}{got}"
            if self.le is not None and not value <= self.le:
                return None, f"must be <= {self.le:g}{got}"
            if self.nonzero and value == 0:
                return None, "must not be zero"
            value = float(value) if self.kind == "number" else value
        elif self.kind == "string":
            if not isinstance(value, str) or not value:
                return None, f"must be a non-empty string{got}"
        elif self.kind == "bool":
            if not isinstance(value, bool):
                return None, f"must be true or false{got}"
        elif self.kind == "strings":
            if not isinstance(value, list) or not all(isinstance(v, str) and v for v in value):
                return None, f"must be a list of non-empty strings{got}"
            value = tuple(value)
        else:  # pragma: no cover - a programming error in a Key table
            raise ValueError(f"unknown key kind {self.kind!r}")
        if self.choices is not None and value not in self.choices:
            return None, f"must be one of {list(self.choices)}{got}"
        return value, None


def table(problems: Problems, path: tuple[str, ...], value: Any) -> dict[str, Any] | None:
    """``value`` if it is a table (absent: empty), else None with a problem noted."""
    if value is None:
        return {}
    if not isinstance(value, dict):
        problems.add(path, f"must be a table, got {value!r}")
        return None
    return value


def read(
    problems: Problems,
    path: tuple[str, ...],
    given: dict[str, Any],
    keys: dict[str, Key],
    *,
    extra: tuple[str, ...] = (),
    defaults: bool = True,
) -> dict[str, Any]:
    """Check ``given`` against ``keys``; unknown keys (not in ``extra``) are problems.

    Returns the valid values and, when ``defaults``, the defaults of keys not given (a
    missing required key is a problem); without ``defaults`` only the given keys count.
    """
    out: dict[str, Any] = {}
    for name, value in given.items():
        key = keys.get(name)
        if key is None:
            if name not in extra:
                known = sorted([*keys, *extra])
                problems.add(path, f"unknown key {name!r}; known: {known}")
            continue
        checked, error = key.check(value)
        if error is not None:
            problems.add(path, f"{name} {error}")
        else:
            out[name] = checked
    for name, key in keys.items():
        if name in given or not defaults:
            continue
        if key.default is REQUIRED:
            problems.add(path, f"{name} is required{key.hint}")
        elif defaults:
            out[name] = key.default
    return out
