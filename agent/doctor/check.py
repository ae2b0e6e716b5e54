"""One doctor check's outcome, and the exit code of a list of them."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

OK, WARN, FAIL = "ok", "warn", "FAIL"
EXIT = {OK: 0, WARN: 1, FAIL: 3}


@dataclass(frozen=True)
class Check:
    """``status`` of the check ``name``: why (``reason``) and, unless ok, what to do (``fix``);
    ``values`` the measured numbers (SI) for the JSON report."""

    status: str
    name: str
    reason: str
    fix: str = ""
    values: dict[str, Any] = field(default_factory=dict)

    def line(self) -> str:
        text = f"{self.status:<4}  {self.name}: {self.reason}"
        if self.fix and self.status != OK:
            text += f"\n      fix: {self.fix}"
        return text

    def to_json(self) -> dict[str, Any]:
        return {"status": self.status, "name": self.name, "reason": self.reason,
                "fix": self.fix, "values": self.values}


def ok(name: str, reason: str, **values: Any) -> Check:
    return Check(OK, name, reason, "", values)


def warn(name: str, reason: str, fix: str, **values: Any) -> Check:
    return Check(WARN, name, reason, fix, values)


def fail(name: str, reason: str, fix: str, **values: Any) -> Check:
    return Check(FAIL, name, reason, fix, values)


def exit_code(checks: list[Check]) -> int:
    """0 all ok, 1 a warning, 3 a failure."""
    return max((EXIT[c.status] for c in checks), default=0)
