"""The engine's one refusal: a log that cannot calibrate (with the result, when one exists)."""

from __future__ import annotations

from contract.result import Result


class InsufficientData(Exception):
    """The log cannot calibrate: too short, no motion, or parameters unobservable."""

    def __init__(self, message: str, result: Result | None = None) -> None:
        super().__init__(message)
        self.result = result
