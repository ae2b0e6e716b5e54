"""Continuous count from a counter that wraps: encoder counts (int32, uint32, 16-bit, ...)
and sensor clocks (the NAV350's uint32 milliseconds)."""

from __future__ import annotations


class CounterUnwrapper:
    """Accumulate a wrapping counter of ``bits`` bits into an unbounded integer count.

    Each step is taken as the shortest way round the counter, so the counter must move less
    than half its range between two readings. The first reading sets the start.
    """

    def __init__(self, bits: int) -> None:
        if bits < 2:
            raise ValueError(f"a counter needs at least 2 bits, got {bits}")
        self._modulus = 1 << bits
        self._half = self._modulus >> 1
        self._last: int | None = None
        self._total = 0
        self.wraps = 0

    @property
    def total(self) -> int | None:
        """The count after the last reading; None before the first."""
        return None if self._last is None else self._total

    def _delta(self, raw: int, last: int) -> int:
        delta = (raw - last) % self._modulus
        return delta - self._modulus if delta >= self._half else delta

    def peek(self, raw: int) -> int:
        """The count ``raw`` would give as the next reading, without taking it."""
        raw = int(raw)
        if self._last is None:
            return raw
        return self._total + self._delta(raw, self._last)

    def update(self, raw: int) -> int:
        """Take the reading ``raw``; the cumulative count after it."""
        raw = int(raw)
        if self._last is None:
            self._total = raw
        else:
            delta = self._delta(raw, self._last)
            if delta != raw - self._last:
                self.wraps += 1  # the counter went round its end (signed or unsigned)
            self._total += delta
        self._last = raw
        return self._total

    def reset(self) -> None:
        self._last = None
        self._total = 0
