"""Freshness policy: when the joints' readings make one joint sample (any number of joints).

``pair`` (default): a sample when every joint has a reading not used before and all their
stamps lie within ``max_skew``; the sample takes the latest stamp. A joint role as policy
(``wheel``, ``left``, ...): a sample on each reading of that joint, with the other joints'
latest readings if none is older than ``max_age``. A joint whose latest reading is older
than ``max_age`` when another reports is stale: flagged and counted, and no value is
invented for it.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

log = logging.getLogger(__name__)

ROLES = ("wheel", "steering")  # the reference tricycle's


@dataclass
class _Latest:
    value: float
    stamp_ns: int
    used: bool = False


class Pairing:
    """Turn per-joint readings into (stamp_ns, value per role in ``roles`` order) samples."""

    def __init__(
        self,
        policy: str = "pair",
        max_skew: float = 0.02,
        max_age: float = 0.2,
        roles: tuple[str, ...] = ROLES,
    ) -> None:
        if policy not in ("pair", *roles):
            raise ValueError(f"unknown freshness policy {policy!r}")
        if len(set(roles)) != len(roles) or not roles:
            raise ValueError(f"joint roles must be distinct and not none, got {roles}")
        self.policy = policy
        self.roles = tuple(roles)
        self.max_skew_ns = int(max_skew * 1e9)
        self.max_age_ns = int(max_age * 1e9)
        self._latest: dict[str, _Latest] = {}
        self._first_ns: int | None = None
        self.stale = {r: False for r in self.roles}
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

    def offer(
        self, role: str, value: float, stamp_ns: int
    ) -> tuple[int, *tuple[float, ...]] | None:
        """Take one reading; return a sample (stamp_ns, *values in role order) when one is due."""
        mine = self._latest.get(role)
        if mine is not None and not mine.used and self.policy == "pair":
            self.counts["unpaired"] += 1
        self._latest[role] = mine = _Latest(value, stamp_ns)
        self._flag(role, False, stamp_ns)
        if self._first_ns is None:
            self._first_ns = stamp_ns
        others = [r for r in self.roles if r != role]
        too_old = False
        for other in others:
            theirs = self._latest.get(other)
            if theirs is None:  # not seen yet: stale only once max_age has passed
                old = stamp_ns - self._first_ns > self.max_age_ns
            else:
                old = abs(stamp_ns - theirs.stamp_ns) > self.max_age_ns
            self._flag(other, old, stamp_ns)
            too_old = too_old or old
        found = [self._latest.get(r) for r in self.roles]
        latest = [x for x in found if x is not None]
        complete = len(latest) == len(found)  # every role has a reading
        if self.policy == "pair":
            if not complete or any(x.used and x is not mine for x in latest):
                return None
            stamps = [x.stamp_ns for x in latest]
            if max(stamps) - min(stamps) > self.max_skew_ns:
                return None
            stamp = max(stamps)
        elif role == self.policy:
            if not complete or too_old:
                self.counts["stale_drops"] += 1
                return None
            stamp = stamp_ns
        else:
            return None
        for x in latest:
            x.used = True
        self.counts["samples"] += 1
        return (stamp, *(x.value for x in latest))

    def reset(self) -> None:
        """Forget the latest readings (after a bus reconnect)."""
        self._latest.clear()
        self._first_ns = None
