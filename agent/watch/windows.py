"""Which windows of the recording to calibrate: length, spacing, the motion they need.

``Motion`` keeps the body motion of the joint samples (travel and |turn| per sample, from
the model's increments and the calibration in force) for the last window's worth of time;
``Planner`` says when the next window is due (every ``every_s`` s, ``window_s`` long, never
reaching back before the last reset) and whether it moved enough to be worth calibrating.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping

import numpy as np

from calib.models import KinematicModel, get_model
from contract.watch import WatchSection


class Motion:
    """Travel (m) and |turn| (rad) of the joint samples fed, per sample, for ``keep_s`` s."""

    def __init__(
        self, model: KinematicModel | str, params: Mapping[str, float], keep_s: float
    ) -> None:
        self.model = get_model(model) if isinstance(model, str) else model
        defaults = {p.name: p.default for p in self.model.parameters if p.default is not None}
        self.params = {**defaults, **params}
        self.keep_ns = int(keep_s * 1e9)
        self._last: np.ndarray | None = None
        self._steps: deque[tuple[int, float, float]] = deque()
        self.latest_ns: int | None = None  # the newest stamp fed

    def feed(self, stamp_ns: int, positions: np.ndarray) -> None:
        q = np.asarray(positions, dtype=float)
        self.latest_ns = int(stamp_ns) if self.latest_ns is None else max(
            self.latest_ns, int(stamp_ns))
        if self._last is not None:
            dx, dy, dth = self.model.increments(self._last[None], q[None], self.params)
            travel = float(np.hypot(dx[0], dy[0]))
            self._steps.append((int(stamp_ns), travel, abs(float(dth[0]))))
        self._last = q
        while self._steps and self._steps[0][0] < stamp_ns - self.keep_ns:
            self._steps.popleft()

    def arrived(self, end_ns: int) -> bool:
        """Whether a sample stamped at or after ``end_ns`` has been fed: a window ending
        then has all its samples (they come in stamp order, however late)."""
        return self.latest_ns is not None and self.latest_ns >= end_ns

    def between(self, start_ns: int, end_ns: int) -> tuple[float, float]:
        """Travel (m) and |turn| (rad) of the samples stamped in [start_ns, end_ns]."""
        travel = turn = 0.0
        for stamp, ds, dth in self._steps:
            if start_ns <= stamp <= end_ns:
                travel += ds
                turn += dth
        return travel, turn


class Planner:
    """When the next window is due, and whether it has the motion it needs."""

    def __init__(self, section: WatchSection, start_ns: int) -> None:
        self.section = section
        self.reset(start_ns)

    def reset(self, start_ns: int) -> None:
        """Windows from now on start at ``start_ns`` or later (a new calibration in force)."""
        self.floor_ns = int(start_ns)
        self.last_end_ns = int(start_ns)

    def due(self, now_ns: int) -> tuple[int, int] | None:
        """The window ending now when one is due: every ``every_s`` s once a whole
        ``window_s`` lies after the last reset."""
        length, every = int(self.section.window_s * 1e9), int(self.section.every_s * 1e9)
        if now_ns - self.floor_ns < length or now_ns - self.last_end_ns < every:
            return None
        self.last_end_ns = now_ns
        return now_ns - length, now_ns

    def shortfall(self, travel: float, turn: float) -> list[str]:
        """Why a window with this motion is not worth calibrating (empty: it is)."""
        out = []
        if travel < self.section.min_travel:
            out.append(
                f"too little motion: {travel:.1f} m of travel, needs {self.section.min_travel:g}"
            )
        if turn < self.section.min_turn:
            out.append(
                f"too little turning: {np.degrees(turn):.0f} deg, needs "
                f"{np.degrees(self.section.min_turn):.0f}"
            )
        return out
