"""Record the sources a robot file configures into one MCAP log in the contract."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from pathlib import Path

from contract.robotfile import RobotSpec
from contract.writer import LogWriter
from drivers.source import Source

FLUSH_EVERY_S = 1.0


def sources_for(spec: RobotSpec) -> list[Source]:
    """One driver per configured section: [nav350] -> laser, [can] -> joints."""
    sources: list[Source] = []
    if spec.nav350 is not None:
        from drivers.nav350.source import source_from_robot as nav350_source

        sources.append(nav350_source(spec))
    if spec.can is not None:
        from drivers.can.source import source_from_robot as can_source

        sources.append(can_source(spec))
    return sources


def record(
    sources: list[Source],
    output: Path,
    stop: threading.Event,
    seconds: float | None = None,
    on_flush: Callable[[dict[str, int]], None] | None = None,
) -> dict[str, int]:
    """Write every source's messages until ``stop`` is set or ``seconds`` have passed.

    The log is flushed every second, so a crash loses at most the last second.
    Returns the number of messages written per topic.
    """
    counts: dict[str, int] = {}
    deadline = None if seconds is None else time.monotonic() + seconds
    with LogWriter(output) as log:

        def drain(timeout: float) -> None:
            for source in sources:
                for m in source.read(timeout=timeout):
                    log.write(m.topic, m.schema, m.message, m.stamp_ns)
                    counts[m.topic] = counts.get(m.topic, 0) + 1

        for source in sources:
            source.start()
        try:
            last_flush = time.monotonic()
            while not stop.is_set() and (deadline is None or time.monotonic() < deadline):
                drain(0.05)
                if time.monotonic() - last_flush >= FLUSH_EVERY_S:
                    log.flush()
                    last_flush = time.monotonic()
                    if on_flush:
                        on_flush(counts)
        finally:
            for source in sources:
                source.stop()
            drain(0.0)  # what arrived before the sources stopped
    return counts
