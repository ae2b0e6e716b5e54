"""Values made strict JSON (no NaN or Infinity, only text UTF-8 can write), for the agent
that publishes and stores them and the fleet service that shows them."""

from __future__ import annotations

import math
from collections.abc import Mapping
from datetime import datetime
from pathlib import Path
from typing import Any, TypeGuard


def json_ready(value: Any) -> Any:
    """JSON-ready copy: non-finite floats become null, times ISO strings, paths strings."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_ready(v) for v in value]
    if isinstance(value, datetime):
        return value.isoformat()
    if isinstance(value, Path):
        return str(value)
    return value


def finite_number(value: Any) -> TypeGuard[int | float]:
    """Whether ``value`` is an int or float (not a bool) that is finite as a float."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:  # an int beyond any float
        return False


def utf8_text(value: str) -> bool:
    """Whether ``value`` can be written as UTF-8 (it holds no lone surrogate, such as a
    ``\\ud800`` JSON escape decodes to)."""
    try:
        value.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True
