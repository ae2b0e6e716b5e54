"""Freshness policy: when a wheel and a steering reading make one joint sample.

``pair`` (default): a sample when both joints have a reading not used before and their
stamps lie within ``max_skew``; the sample takes the later stamp. ``wheel`` / ``steering``:
a sample on each reading of that joint, with the other joint's latest reading if it is no
older than ``max_age``. A joint whose latest reading is older than ``max_age`` when the
other reports is stale: flagged and counted, and no value is invented for it.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

log = logging.getLogger(__name__)

ROLES = ("wheel", "steering")


@dataclass
class _Latest:
    value: float
    stamp_ns: int
    used: bool = False


class Pairing:
    """Turn per-joint readings into (stamp_ns, wheel, steering) samples."""

    def __init__(self, policy: str = "pair", max_skew: float = 0.02, max_age: float = 0.2) -> None:
        if policy not in ("pair", *ROLES):
            raise ValueError(f"unknown freshness policy {policy!r}")
        self.policy = policy
        self.max_skew_ns = int(max_skew * 1e9)
        self.max_age_ns = int(max_age * 1e9)
        self._latest: dict[str, _Latest] = {}
        self._first_ns: int | None = None
        self.stale = {r: False for r in ROLES}
        self.counts = {"samples": 0, "unpaired": 0, "stale_episodes": 0, "stale_drops": 0}

    def _flag(self, role: str, stale: bool, now_ns: int) -> None:
        if stale and not self.stale[role]:
            self.counts["stale_episodes"] += 1
            latest = self._latest.get(role)
            age = (
                "never seen" if latest is None else f"{(now_ns - latest.stamp_ns) / 1e9:.3f} s old"
            )
            log.warning("CAN %s data is stale (%s)", role, age)
        elif not stale and self.stale[role]:
            log.info("CAN %s data is fresh again", role)
        self.stale[role] = stale

    def offer(self, role: str, value: float, stamp_ns: int) -> tuple[int, float, float] | None:
        """Take one reading; return a sample (stamp_ns, wheel, steering) when one is due."""
        other = "steering" if role == "wheel" else "wheel"
        mine = self._latest.get(role)
        if mine is not None and not mine.used and self.policy == "pair":
            self.counts["unpaired"] += 1
        self._latest[role] = mine = _Latest(value, stamp_ns)
        self._flag(role, False, stamp_ns)
        theirs = self._latest.get(other)
        if self._first_ns is None:
            self._first_ns = stamp_ns
        if theirs is None:  # not seen yet: stale only once max_age has passed
            too_old = stamp_ns - self._first_ns > self.max_age_ns
        else:
            too_old = abs(stamp_ns - theirs.stamp_ns) > self.max_age_ns
        self._flag(other, too_old, stamp_ns)
        if self.policy == "pair":
            if theirs is None or theirs.used:
                return None
            if abs(stamp_ns - theirs.stamp_ns) > self.max_skew_ns:
                return None
            stamp = max(stamp_ns, theirs.stamp_ns)
        elif role == self.policy:
            if theirs is None or too_old:
                self.counts["stale_drops"] += 1
                return None
            stamp = stamp_ns
        else:
            return None
        mine.used = True
        theirs.used = True
        self.counts["samples"] += 1
        values = {role: value, other: theirs.value}
        return stamp, values["wheel"], values["steering"]

    def reset(self) -> None:
        """Forget the latest readings (after a bus reconnect)."""
        self._latest.clear()
        self._first_ns = None
