"""Argparse types shared by the commands: bounded finite numbers with worded errors."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable


def within(
    value: float, low: float | None, high: float | None = None, strict_low: bool = False
) -> bool:
    """Whether ``value`` is finite and within [low, high] (low excluded if strict_low): the
    one range check of the command line and of the fleet's requests."""
    if not math.isfinite(value):
        return False
    if low is not None and (value <= low if strict_low else value < low):
        return False
    return high is None or value <= high


def number(
    kind: type, low: float | None, high: float | None = None, strict_low: bool = False
) -> Callable[[str], int | float]:
    """An argparse type: a finite ``kind`` within [low, high] (low excluded if strict_low)."""

    def parse(text: str) -> int | float:
        try:
            value = kind(text)
        except ValueError:
            what = "an integer" if kind is int else "a number"
            raise argparse.ArgumentTypeError(f"not {what}: {text!r}") from None
        positive = low == 0 and strict_low
        if within(value, low, high, strict_low):
            return value
        if not math.isfinite(value):
            what = "a positive number" if positive else "finite"
            raise argparse.ArgumentTypeError(f"must be {what}, got {text}")
        if positive and value <= 0:
            raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
        if low is not None and (value <= low if strict_low else value < low):
            raise argparse.ArgumentTypeError(
                f"must be {'>' if strict_low else '>='} {low:g}, got {text}"
            )
        raise argparse.ArgumentTypeError(f"must be <= {high:g}, got {text}")

    parse.__name__ = kind.__name__
    return parse


positive_float = number(float, 0.0, strict_low=True)  # > 0
positive_int = number(int, 1)  # >= 1
