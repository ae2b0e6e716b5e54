"""Record the sources a robot file configures into one MCAP log in the contract."""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from agent.recorder import EVENTS_TOPIC
from contract.messages import event_message
from contract.robotfile import RobotFile
from contract.writer import LogWriter
from drivers.can.source import source_from_robot as can_source
from drivers.nav350.source import sources_from_robot as nav350_sources
from drivers.source import Source

FLUSH_EVERY_S = 1.0


def sources_for(spec: RobotFile) -> list[Source]:
    """One driver per configured section: [nav350] -> laser (each [nav350.<laser>] its
    own), [can] -> joints."""
    sources: list[Source] = []
    if spec.nav350 is not None:
        sources.extend(nav350_sources(spec))
    if spec.can is not None:
        sources.append(can_source(spec))
    return sources


def record(
    sources: Sequence[Source],
    output: Path,
    stop: threading.Event,
    seconds: float | None = None,
    on_flush: Callable[[dict[str, int]], None] | None = None,
) -> dict[str, int]:
    """Write every source's messages until ``stop`` is set or ``seconds`` have passed.

    The log is flushed every second, so a crash loses at most the last second. A driver
    that raises is stopped and logged as a ``fault`` event on ``/selfcal/events``; the
    others keep recording. Returns the number of messages written per topic.
    """
    counts: dict[str, int] = {}
    deadline = None if seconds is None else time.monotonic() + seconds
    running = list(sources)
    with LogWriter(output) as log:

        def fault(source: Source, stage: str, exc: Exception) -> None:
            """A driver that raises is dropped; the others go on (and the log says so)."""
            if source in running:
                running.remove(source)
            text = f"{type(exc).__name__}: {exc}"
            print(f"selfcal: driver {source.name} failed in {stage}: {text}", file=sys.stderr)
            now = time.time_ns()
            event = {"kind": "fault", "t_ns": now, "source": source.name, "error": text}
            log.write(EVENTS_TOPIC, "std_msgs/msg/String", event_message(event), now)

        def drain(timeout: float) -> None:
            for source in list(running):
                try:
                    messages = source.read(timeout=timeout)
                except Exception as exc:  # noqa: BLE001 - isolate a broken driver
                    fault(source, "read", exc)
                    continue
                for m in messages:
                    log.write(m.topic, m.schema, m.message, m.stamp_ns)
                    counts[m.topic] = counts.get(m.topic, 0) + 1

        for source in sources:
            try:
                source.start()
            except Exception as exc:  # noqa: BLE001 - isolate a broken driver
                fault(source, "start", exc)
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
            for source in list(running):
                try:
                    source.stop()
                except Exception as exc:  # noqa: BLE001 - isolate a broken driver
                    fault(source, "stop", exc)
            drain(0.0)  # what arrived before the sources stopped
    return counts
