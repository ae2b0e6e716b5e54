"""What every sensor driver offers the recorder and the agent: log-contract messages.

A driver is a ``Source``: started once, polled for the messages it produced since the last
call (each a topic, a schema name of ``contract.messages.SCHEMAS``, the message as a dict in the
ROS 2 layout, and its stamp in ns), stopped once. ``stats()`` reports what it counted
(frames, drops, reconnects) for status displays. Sources never raise on bad data.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol


@dataclass(frozen=True)
class LogMessage:
    topic: str
    schema: str
    message: dict[str, Any]
    stamp_ns: int


class Source(Protocol):
    name: str

    def start(self) -> None: ...

    def read(self, timeout: float) -> list[LogMessage]:
        """Messages produced since the last call; waits up to ``timeout`` s for the first."""
        ...

    def stop(self) -> None: ...

    def stats(self) -> dict[str, int]: ...
