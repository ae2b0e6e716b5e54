"""Confirm a drift by agreeing windows, as a deviation estimator trusts only agreeing runs.

Feed each window's judgement in order. A ``drift`` window agrees with the previous one
when the two name some parameter in common and, on every parameter either names, the
estimates lie within the larger of its minimum change and ``z_threshold`` combined sigma
of each other: a moved parameter near the threshold, named by one window and not the
next, does not hold back a drift both see. ``confirm`` agreeing drift windows in a row
confirm the drift (once; later agreeing windows only add to it), naming the parameters
every one of them names. A ``consistent`` window ends a streak; an ``insufficient`` one
neither breaks nor extends it. ``reset`` starts over (a new calibration in force).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from agent.watch.judge import CONSISTENT, DRIFT
from contract.params import is_angle
from contract.watch import WatchSection


@dataclass
class Window:
    """A judged drift window as the confirmer needs it."""

    id: str
    drifted: tuple[str, ...]
    estimate: dict[str, float]
    sigma: dict[str, float]
    z: dict[str, float]
    end_ns: int = 0


@dataclass
class Confirmed:
    """A confirmed drift: the agreeing windows (oldest first), the latest estimate."""

    windows: list[Window] = field(default_factory=list)

    @property
    def drifted(self) -> tuple[str, ...]:
        """The parameters every agreeing window names (in the latest window's order)."""
        return tuple(name for name in self.windows[-1].drifted
                     if all(name in w.drifted for w in self.windows))

    @property
    def ids(self) -> list[str]:
        return [w.id for w in self.windows]


class Confirmer:
    """Streaks of agreeing drift windows; ``feed`` returns a Confirmed drift once."""

    def __init__(self, section: WatchSection) -> None:
        self.section = section
        self.streak: list[Window] = []
        self.confirmed: Confirmed | None = None

    def reset(self) -> None:
        self.streak, self.confirmed = [], None

    def agrees(self, a: Window, b: Window) -> bool:
        if not set(a.drifted) & set(b.drifted):
            return False
        for name in sorted(set(a.drifted) | set(b.drifted)):
            if name not in a.estimate or name not in b.estimate:
                return False
            gap = abs(a.estimate[name] - b.estimate[name])
            spread = self.section.z_threshold * math.hypot(a.sigma.get(name, 0.0),
                                                        b.sigma.get(name, 0.0))
            if gap > max(self.section.change_needed(name, is_angle(name)), spread):
                return False
        return True

    def feed(self, verdict: str, window: Window | None) -> Confirmed | None:
        """Take one window's verdict (its Window for a drift); a new confirmation or None."""
        if verdict == CONSISTENT:
            self.streak = []
            return None
        if verdict != DRIFT or window is None:
            return None
        if self.confirmed is not None:
            if self.agrees(self.confirmed.windows[-1], window):
                self.confirmed.windows.append(window)
            return None
        if self.streak and not self.agrees(self.streak[-1], window):
            self.streak = []
        self.streak.append(window)
        if len(self.streak) >= self.section.confirm:
            self.confirmed = Confirmed(list(self.streak))
            return self.confirmed
        return None


def window_of(entry: Mapping[str, Any]) -> Window:
    """The confirmer's view of a judged window entry (the ``watch/<id>.json`` body)."""
    return Window(
        id=str(entry["id"]),
        drifted=tuple(entry.get("drifted") or ()),
        estimate={k: float(v) for k, v in (entry.get("parameters") or {}).items()},
        sigma={k: float(v) for k, v in (entry.get("uncertainty") or {}).items() if v is not None},
        z={k: float(v) for k, v in (entry.get("z") or {}).items()},
        end_ns=int((entry.get("window") or {}).get("end_ns", 0)),
    )
