"""Map the NAV350's uint32 millisecond clock to host time: unwrap, offset and drift.

Each sample pairs a sensor time with the host time its data arrived. Arrival is later
than the event by a delay that is never negative, so the mapping is the lower envelope
of (host - sensor) under a drift fitted over a sliding window: an offset that follows
the earliest arrivals, a drift (ppm-level rate error) from a least-squares fit of the
points near that envelope. A sample whose sensor time does not advance is refused (the
caller drops it); a jump back of more than ``reset_after_s``, or forward of more than
``max_gap_s``, is a sensor restart and starts the filter over.

``FirstBeamStamper`` applies it to NAV350 answers: an answer about a revolution cannot
leave before that revolution's sweep ended (``timestampStart`` + one scan period), so the
filter is fed the end of the sweep and maps ``timestampStart``, the first beam. Its
receive time is later still by the poll's phase (a poll that finds a completed revolution
the client has not seen is answered at once, up to a period after that sweep ended),
processing and transmission; all one-sided, so the envelope settles on the answers that
waited for their sweep to end, which a client polling as soon as it has an answer gets
from its second answer on; answers are held until a few agree on it (``settled``).
"""

from __future__ import annotations

from collections import deque
from typing import Generic, TypeVar

import numpy as np

from drivers.unwrap import CounterUnwrapper

CLOCK_BITS = 32
WRAP = 1 << CLOCK_BITS
T = TypeVar("T")


class SensorClock:
    """Sensor ms (uint32, wrapping) -> host ns; feed with ``update``, map with ``to_host_ns``."""

    def __init__(
        self,
        window_s: float = 60.0,
        max_samples: int = 512,
        min_span_s: float = 5.0,
        max_drift: float = 1e-3,
        trim_s: float = 0.005,
        reset_after_s: float = 5.0,
        max_gap_s: float = 3600.0,
        settle_count: int = 3,
    ) -> None:
        self.window_s = window_s
        self.min_span_s = min_span_s
        self.max_drift = max_drift
        self.trim_s = trim_s
        self.reset_after_s = reset_after_s
        self.max_gap_s = max_gap_s
        self.settle_count = settle_count
        self._samples: deque[tuple[float, float]] = deque(maxlen=max_samples)
        self.backwards = 0  # samples refused because the sensor time did not advance
        self.resets = 0  # restarts of the filter after a jump (not counting the first)
        self.drift = 0.0
        self._offset = 0.0
        self._counter = CounterUnwrapper(CLOCK_BITS)
        self._s_ref = 0  # unwrapped ms at the first sample
        self._h_ref = 0  # host ns at the first sample
        self._since_fit = 0
        self._settled = False

    @property
    def started(self) -> bool:
        return self._counter.total is not None

    def unwrap(self, sensor_ms: int) -> int:
        """Unwrapped ms of ``sensor_ms``, taken as the nearest to the last accepted sample."""
        return self._counter.peek(sensor_ms)

    def reset(self) -> None:
        """Forget everything (a new sensor session); counters are kept."""
        self._samples.clear()
        self._counter.reset()
        self.drift = 0.0
        self._offset = 0.0
        self._settled = False

    @property
    def settled(self) -> bool:
        """Whether ``settle_count`` samples lie within ``trim_s`` of the envelope.

        One sample alone may sit far above it (delays are one-sided, a poll's phase up to a
        scan period); several with independent delays agreeing that closely are at the
        floor, not all late by the same amount. Then the mapping is tight.
        """
        if not self._settled and len(self._samples) >= 2:
            arr = np.asarray(self._samples)
            resid = arr[:, 1] - self.drift * arr[:, 0]
            near = np.count_nonzero(resid - self._offset < self.trim_s)
            self._settled = bool(near >= self.settle_count)
        return self._settled

    def update(self, sensor_ms: int, host_ns: int) -> bool:
        """Add a sample; False (and counted) if the sensor time did not advance."""
        last = self._counter.total
        if last is not None:
            step_s = (self.unwrap(sensor_ms) - last) / 1000.0
            if step_s <= 0.0 and -step_s <= self.reset_after_s:
                self.backwards += 1
                return False
            if step_s <= 0.0 or step_s > self.max_gap_s:
                self.resets += 1
                self.reset()
        if self._counter.total is None:
            self._s_ref = sensor_ms
            self._h_ref = host_ns
        u = self._counter.update(sensor_ms)
        s = (u - self._s_ref) / 1000.0
        o = (host_ns - self._h_ref) / 1e9 - s
        self._samples.append((s, o))
        while self._samples and s - self._samples[0][0] > self.window_s:
            self._samples.popleft()
        self._since_fit += 1
        if self._since_fit >= 8 or len(self._samples) <= 2:
            self._fit()
        else:
            self._offset = min(self._offset, o - self.drift * s)
        return True

    def _fit(self) -> None:
        self._since_fit = 0
        arr = np.asarray(self._samples)
        s, o = arr[:, 0], arr[:, 1]
        resid = o - self.drift * s
        floor = resid.min()
        if s[-1] - s[0] >= self.min_span_s:
            near = resid - floor < self.trim_s
            if np.count_nonzero(near) >= 3 and np.ptp(s[near]) >= self.min_span_s / 2:
                slope = np.polyfit(s[near], o[near], 1)[0]
                self.drift = float(np.clip(slope, -self.max_drift, self.max_drift))
                resid = o - self.drift * s
                floor = resid.min()
        self._offset = float(floor)

    def to_host_ns(self, sensor_ms: int) -> int:
        """Host ns of a sensor time near the latest sample (call after one ``update``)."""
        if self._counter.total is None:
            raise RuntimeError("SensorClock.to_host_ns before any update")
        s = (self.unwrap(sensor_ms) - self._s_ref) / 1000.0
        return self._h_ref + round((s + self._offset + self.drift * s) * 1e9)


class FirstBeamStamper(Generic[T]):
    """Host stamps of revolutions' first beams from NAV350 answers (see the module docstring).

    ``add(item, timestamp_start_ms, receive_ns)`` returns the items released now with their
    stamps (host ns of the first beam), or None when the sensor time did not advance (the
    caller drops the answer). Items are held until the clock has ``settled`` (usually only
    the first answer of a session), at most ``max_held`` answers.
    """

    def __init__(
        self, period_s: float, clock: SensorClock | None = None, max_held: int = 16
    ) -> None:
        self.period_ms = round(period_s * 1000.0)
        self.clock = clock or SensorClock()
        self.max_held = max_held
        self._held: list[tuple[T, int]] = []

    def add(self, item: T, timestamp_start_ms: int, receive_ns: int) -> list[tuple[T, int]] | None:
        end_ms = (timestamp_start_ms + self.period_ms) % WRAP
        if not self.clock.update(end_ms, receive_ns):
            return None
        self._held.append((item, timestamp_start_ms))
        if not self.clock.settled and len(self._held) < self.max_held:
            return []
        out = [(it, self.clock.to_host_ns(ms)) for it, ms in self._held]
        self._held.clear()
        return out

    def reset(self) -> int:
        """A new session: forget the clock and the held answers; how many were dropped."""
        dropped = len(self._held)
        self._held.clear()
        self.clock.reset()
        return dropped
