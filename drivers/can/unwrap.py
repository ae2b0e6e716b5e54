"""Continuous count from an encoder counter that wraps (int32, uint32, 16-bit, ...)."""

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
        return None if self._last is None else self._total

    def update(self, raw: int) -> int:
        """The cumulative count after the reading ``raw``."""
        raw = int(raw)
        if self._last is None:
            self._total = raw
        else:
            delta = (raw - self._last) % self._modulus
            if delta >= self._half:
                delta -= self._modulus
            if delta != raw - self._last:
                self.wraps += 1  # the counter went round its end (signed or unsigned)
            self._total += delta
        self._last = raw
        return self._total

    def reset(self) -> None:
        self._last = None
        self._total = 0
