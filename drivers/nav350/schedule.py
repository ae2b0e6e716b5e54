"""When a NAV350's revolutions happen on the host clock, and its own uint32 ms clock then."""

from __future__ import annotations

import math
from typing import Protocol

WRAP = 1 << 32


class Schedule(Protocol):
    """When revolutions happen on the host's monotonic clock, and the sensor's clock then."""

    first: int  # the earliest revolution index
    last: int | None  # the latest one (the sensor stops turning after it), None: no end

    def start(self, k: int) -> float:
        """Host monotonic time of revolution ``k``'s first beam."""
        ...

    def index_at(self, t: float) -> int:
        """The revolution in progress at monotonic time ``t`` (``first - 1`` before it)."""
        ...

    def sensor_ms(self, k: int) -> int:
        """The sensor's uint32 ms clock at revolution ``k``'s first beam."""
        ...


class PeriodicSchedule:
    """Revolutions every ``period`` sensor seconds from ``t0``; a drifting uint32 ms clock."""

    first = 0

    def __init__(
        self,
        t0: float,
        period: float,
        clock_start_ms: int = 0,
        drift_ppm: float = 0.0,
        last: int | None = None,
    ) -> None:
        self.last = last
        self.t0 = t0
        self.period = period
        self.clock_start_ms = clock_start_ms
        self.rate = 1.0 + drift_ppm * 1e-6  # sensor seconds per host second

    def start(self, k: int) -> float:
        return self.t0 + k * self.period / self.rate

    def index_at(self, t: float) -> int:
        return math.floor((t - self.t0) * self.rate / self.period)

    def sensor_ms(self, k: int) -> int:
        return int(self.clock_start_ms + round(k * self.period * 1000.0)) % WRAP
