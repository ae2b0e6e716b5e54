"""The agent's flight recorder: drivers' messages into rotating, crash-safe MCAP segments.

Files are ``<robot>_<UTC yyyymmddThhmmss>_<seq>.mcap``, named ``.mcap.active`` while being
written. Every ``chunk_s`` the open zstd chunk is closed and handed to the OS (what a
kill -9 cannot take away), every ``flush_s`` the file is fsynced (what a power loss cannot
take away), every ``segment_s`` the segment is finished and a new one started. Each segment
begins with ``/tf_static`` (the calibration in force) so it stands alone in Foxglove;
agent events go to ``/selfcal/events``. Retention keeps finished files within a disk budget,
oldest first, never a pinned window. Unfinished segments of a crash are salvaged first.

Threading: every public method takes one lock, so the daemon's main loop may call
``write``/``tick`` while API threads call ``stats``/``pin``/``files_for_window``. Disk I/O
happens only in ``tick``, ``seal``, ``files_for_window`` and ``close`` (and in ``write``
only when a chunk outgrows ``chunk_size``).
"""

from __future__ import annotations

import bisect
import contextlib
import json
import math
import os
import shutil
import threading
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

from agent.latency import (
    LATENCY_EDGES_MS,
    LATENCY_EDGES_NS,
    latency_histogram,
    latency_percentiles,
)
from agent.retention import Pins, Segment, to_delete
from agent.salvage import (
    SalvageReport,
    final_name,
    fsync_dir,
    salvage_active,
    salvage_file,
)
from agent.segments import active_name, index_existing, last_seq, opened_and_seq, safe_id
from contract.messages import event_message, tf_message, transform_message
from contract.writer import LogWriter
from drivers.source import LogMessage

EVENTS_TOPIC = "/selfcal/events"
TF_STATIC_TOPIC = "/tf_static"
_BACKLOG = 100  # events kept while no file can be written
_DELETED_SHOWN = 20  # file names retention deleted, kept for the status (a count for all)


def _finite(value: Any) -> Any:
    """JSON has no NaN or infinity: they become null."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_finite(v) for v in value]
    return value


def open_file(path: Path) -> IO[bytes]:
    """Create a segment file (never overwriting); tests replace it to simulate a full disk."""
    return open(path, "xb")  # noqa: SIM115 - closed by the recorder


class _Open:
    """The segment being written."""

    def __init__(self, path: Path, opened_ns: int, seq: int, chunk_size: int) -> None:
        self.path = path
        self.opened_ns = opened_ns
        self.seq = seq
        self.file: IO[bytes] = open_file(path)
        self.log = LogWriter(self.file, chunk_size=chunk_size)
        self.start_ns: int | None = None
        self.end_ns: int | None = None
        self.messages = 0
        self.in_chunk: list[int] = []  # received_ns of messages in the open chunk
        self.chunk_topics: list[str] = []  # and their topics
        self.unsynced: list[int] = []  # received_ns of messages written out, not yet fsynced

    def note(self, topic: str, log_time: int, received_ns: int) -> None:
        self.start_ns = log_time if self.start_ns is None else min(self.start_ns, log_time)
        self.end_ns = log_time if self.end_ns is None else max(self.end_ns, log_time)
        self.messages += 1
        self.in_chunk.append(received_ns)
        self.chunk_topics.append(topic)

    def overlaps(self, start_ns: int, end_ns: int) -> bool:
        return (
            self.start_ns is not None
            and self.end_ns is not None
            and self.start_ns <= end_ns
            and self.end_ns >= start_ns
        )


class SegmentRecorder:
    """Record log-contract messages into rotating MCAP segments in ``log_dir`` (see module)."""

    def __init__(
        self,
        log_dir: Path,
        robot_id: str,
        segment_s: float | None = 60.0,
        flush_s: float = 1.0,
        disk_budget_bytes: int | None = None,
        clock: Callable[[], int] = time.time_ns,
        *,
        chunk_s: float = 0.05,
        chunk_size: int = 1 << 20,
        retry_s: float = 5.0,
        reservoir: int = 20_000,
    ) -> None:
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.salvaged: list[SalvageReport] = salvage_active(self.log_dir)  # before anything
        self.robot = safe_id(robot_id)
        self.segment_ns = None if segment_s is None else int(segment_s * 1e9)
        self.flush_ns = int(flush_s * 1e9)
        self.chunk_ns = int(chunk_s * 1e9)
        self.retry_ns = int(retry_s * 1e9)
        self.budget = disk_budget_bytes
        self.clock = clock
        self.chunk_size = chunk_size
        self.pins = Pins()
        self._lock = threading.RLock()
        self._segments: list[Segment] = index_existing(self.log_dir, self.robot)
        self._seq = last_seq(self.log_dir)
        self._open: _Open | None = None
        self._failed_path: Path | None = None
        self._retry_at = 0
        self._transform: list[tuple[float, float, float, str, str]] | None = None
        self._backlog: deque[dict[str, Any]] = deque(maxlen=_BACKLOG)
        self._counts: dict[str, int] = {}
        self._dropped: dict[str, int] = {}
        self._invalid: dict[str, int] = {}
        self._latency: deque[int] = deque(maxlen=reservoir)
        self._sync_latency: deque[int] = deque(maxlen=reservoir)
        self._latency_hist = [0] * (len(LATENCY_EDGES_MS) + 1)  # the last: beyond the edges
        self._deleted: deque[str] = deque(maxlen=_DELETED_SHOWN)  # the latest names
        self._deleted_total = 0
        self._failures = 0
        self._last_error = ""
        self._closed = False
        now = clock()
        self._last_chunk = self._last_sync = now
        self._open_segment(now)
        for report in self.salvaged:
            self.event("salvaged", **report.as_event())

    # ------------------------------------------------------------------ writing

    def write(self, msg: LogMessage, received_ns: int | None = None) -> bool:
        """Add one driver message; ``received_ns`` (default: now) is when the daemon got it.

        False when it was not written: no file can be written (counted as dropped) or the
        message does not encode (counted as invalid).
        """
        with self._lock:
            received = self.clock() if received_ns is None else received_ns
            return self._write(msg.topic, msg.schema, msg.message, msg.stamp_ns, received)

    def event(self, kind: str, **fields: Any) -> bool:
        """Write an agent event ``{"kind", "t_ns", **fields}`` (JSON) on ``/selfcal/events``.

        While no file can be written the event waits (up to 100 of them) for the next one.
        """
        with self._lock:
            now = self.clock()
            body = _finite(
                json.loads(json.dumps({**fields, "kind": kind, "t_ns": now}, default=str))
            )
            if self._open is None:
                self._backlog.append(body)
                return False
            return self._write_event(body, now)

    def set_static_transform(
        self, x: float, y: float, yaw: float, parent: str = "base_link", child: str = "laser"
    ) -> None:
        """The calibration in force (m, rad): on ``/tf_static`` now and at each segment start."""
        self.set_static_transforms([(x, y, yaw, parent, child)])

    def set_static_transforms(self, frames: list[tuple[float, float, float, str, str]]) -> None:
        """Several lasers' calibrations in force: (x, y, yaw, parent, child) each, in one
        ``/tf_static`` message now and at each segment start."""
        with self._lock:
            self._transform = [(float(x), float(y), float(w), a, b) for x, y, w, a, b in frames]
            if self._open is not None:
                self._write_transform(self.clock())

    def _write(self, topic: str, schema: str, message: dict, stamp: int, received: int) -> bool:
        segment = self._open
        if segment is None:
            self._dropped[topic] = self._dropped.get(topic, 0) + 1
            return False
        try:
            segment.log.write(topic, schema, message, stamp)
        except OSError as exc:  # a chunk outgrew chunk_size and could not be written
            self._fail(exc, self.clock())
            self._dropped[topic] = self._dropped.get(topic, 0) + 1
            return False
        except Exception:  # noqa: BLE001 - a message that does not encode
            self._invalid[topic] = self._invalid.get(topic, 0) + 1
            return False
        segment.note(topic, stamp, received)
        self._counts[topic] = self._counts.get(topic, 0) + 1
        return True

    def _write_event(self, body: dict[str, Any], now: int) -> bool:
        return self._write(
            EVENTS_TOPIC, "std_msgs/msg/String", event_message(body), body["t_ns"], now
        )

    def _write_transform(self, now: int) -> None:
        assert self._transform is not None
        message = tf_message([
            transform_message(now, parent, child, x, y, yaw)
            for x, y, yaw, parent, child in self._transform
        ])
        self._write(TF_STATIC_TOPIC, "tf2_msgs/msg/TFMessage", message, now, now)

    # ------------------------------------------------------------------ periodic work

    def tick(self) -> list[Path]:
        """Do what is due: write out the chunk, fsync, rotate, retry a failed disk, retention.

        Call it from the main loop at least every ``chunk_s``. Returns the files deleted.
        """
        with self._lock:
            if self._closed:
                return []
            now = self.clock()
            if self._open is None:
                if now >= self._retry_at:
                    self._open_segment(now)
                return self._retention() if self._open is None else []
            if now - self._last_chunk >= self.chunk_ns:
                self._write_out(now)
            due = False
            if self._open is not None and now - self._last_sync >= self.flush_ns:
                self._sync(now)
                due = True
            segment = self._open
            if segment and self.segment_ns and now - segment.opened_ns >= self.segment_ns:
                self._rotate(now)
                due = True
            return self._retention() if due else []

    def _write_out(self, now: int) -> None:
        """Close the open chunk and hand it to the OS (survives the process, not power loss)."""
        segment = self._open
        assert segment is not None
        self._last_chunk = now
        if not segment.in_chunk:
            return
        try:
            segment.log.flush()
        except OSError as exc:
            self._fail(exc, now)
            return
        done = self.clock()
        for r in segment.in_chunk:
            self._latency.append(done - r)
            self._latency_hist[bisect.bisect_left(LATENCY_EDGES_NS, done - r)] += 1
        segment.unsynced.extend(segment.in_chunk)
        segment.in_chunk.clear()
        segment.chunk_topics.clear()

    def _sync(self, now: int) -> None:
        """fsync what was written out (survives power loss)."""
        segment = self._open
        assert segment is not None
        self._last_sync = now
        self._write_out(now)
        if self._open is None or not segment.unsynced:
            return
        try:
            os.fsync(segment.file.fileno())
        except OSError as exc:
            self._fail(exc, now)
            return
        done = self.clock()
        self._sync_latency.extend(done - r for r in segment.unsynced)
        segment.unsynced.clear()

    # ------------------------------------------------------------------ segments

    def _open_segment(self, now: int) -> None:
        try:
            self._seq += 1
            path = active_name(self.log_dir, self.robot, now, self._seq)
            segment = _Open(path, now, self._seq, self.chunk_size)
        except OSError as exc:
            self._note_failure(exc, now)
            return
        self._open = segment
        self._last_chunk = self._last_sync = now
        if self._transform is not None:
            self._write_transform(now)
        while self._backlog and self._open is segment:
            body = self._backlog.popleft()
            self._write_event(body, now)
        if self._failed_path is not None and self._open is segment:
            failed, self._failed_path = self._failed_path, None
            try:
                report = salvage_file(failed)
            except OSError:  # still no room: the next start salvages it
                self._failed_path = failed
            else:
                self._add_finished(report.output, report.start_ns, report.end_ns)
                self.event("salvaged", **report.as_event())

    def _finish(self, now: int) -> Path | None:
        """Finish the open segment: write out, fsync, footer, rename to ``.mcap``."""
        segment = self._open
        if segment is None:
            return None
        self._sync(now)
        if self._open is None:
            return None
        try:
            segment.log.close()  # footer and summary (LogWriter does not close our file)
            segment.file.flush()
            os.fsync(segment.file.fileno())
            segment.file.close()
        except OSError as exc:
            self._fail(exc, now)
            return None
        self._open = None
        self._sync_latency.extend(self.clock() - r for r in segment.unsynced)
        final = final_name(segment.path)
        if segment.messages == 0:
            segment.path.unlink(missing_ok=True)
            return None
        os.replace(segment.path, final)
        fsync_dir(self.log_dir)
        self._segments.append(
            Segment(
                final,
                segment.opened_ns,
                segment.seq,
                final.stat().st_size,
                segment.start_ns,
                segment.end_ns,
            )
        )
        return final

    def _rotate(self, now: int) -> Path | None:
        finished = self._finish(now)
        if self._open is None and not self._closed:
            self._open_segment(now)
        return finished

    def _add_finished(self, path: Path | None, start: int | None, end: int | None) -> None:
        if path is None:
            return
        opened, seq = opened_and_seq(path)
        self._segments.append(Segment(path, opened, seq, path.stat().st_size, start, end))

    def seal(self) -> Path | None:
        """Finish the current segment now and start a new one; the finished file, if any."""
        with self._lock:
            if self._open is None or self._open.messages == 0:
                return None
            return self._rotate(self.clock())

    def files_for_window(self, start_ns: int, end_ns: int) -> list[Path]:
        """The finished files whose data overlap [start_ns, end_ns], in time order.

        If the segment being written overlaps the window it is sealed first, so a
        calibration reads only finished, indexed files. Pin the window first so
        retention cannot take them away.
        """
        with self._lock:
            if self._open is not None and self._open.overlaps(start_ns, end_ns):
                self._rotate(self.clock())
            chosen = [s for s in self._segments if s.overlaps(start_ns, end_ns)]
            chosen.sort(key=lambda s: (s.start_ns, s.opened_ns, s.seq))
            return [s.path for s in chosen]

    def pin(self, start_ns: int, end_ns: int) -> int:
        """Keep every file overlapping [start_ns, end_ns] from retention; a token to unpin."""
        return self.pins.pin(start_ns, end_ns)

    def unpin(self, token: int) -> bool:
        return self.pins.unpin(token)

    # ------------------------------------------------------------------ retention

    def enforce_retention(self) -> list[Path]:
        """Delete the oldest unpinned finished files while over the budget; the deleted."""
        with self._lock:
            return self._retention()

    def _retention(self) -> list[Path]:
        if self.budget is None:
            return []
        active = self._open.file.tell() if self._open is not None else 0
        deleted = []
        for segment in to_delete(self._segments, self.budget, active, self.pins):
            try:
                segment.path.unlink()
            except FileNotFoundError:
                pass
            except OSError:
                continue
            self._segments.remove(segment)
            deleted.append(segment.path)
        if deleted:
            self._deleted.extend(p.name for p in deleted)
            self._deleted_total += len(deleted)
            self.event("retention", deleted=[p.name for p in deleted], budget_bytes=self.budget)
        return deleted

    def disk_free_bytes(self) -> int:
        """Free bytes on the log directory's file system."""
        return shutil.disk_usage(self.log_dir).free

    # ------------------------------------------------------------------ faults

    def _fail(self, exc: OSError, now: int) -> None:
        """The current file cannot be written: drop it (kept as ``.active`` for salvage),
        count the messages of its unwritten chunk as dropped, retry later."""
        segment = self._open
        self._open = None
        if segment is not None:
            for topic in segment.chunk_topics:  # accepted, but never reached the file
                self._counts[topic] -= 1
                self._dropped[topic] = self._dropped.get(topic, 0) + 1
            with contextlib.suppress(OSError):
                segment.file.close()
            if segment.path.exists():
                self._failed_path = segment.path
        self._note_failure(exc, now)

    def _note_failure(self, exc: OSError, now: int) -> None:
        self._failures += 1
        self._last_error = f"{type(exc).__name__}: {exc}"
        self._retry_at = now + self.retry_ns
        self._backlog.append(
            {"kind": "fault", "t_ns": now, "source": "recorder", "error": self._last_error}
        )

    # ------------------------------------------------------------------ status

    def stats(self) -> dict[str, Any]:
        """Counts per topic, drops, latencies (ms), bytes, files, deletions, failures."""
        with self._lock:
            active = self._open.file.tell() if self._open is not None else 0
            return {
                "counts": dict(self._counts),
                "dropped": dict(self._dropped),
                "invalid": dict(self._invalid),
                # received -> written out to the OS; -> fsynced
                "latency_ms": latency_percentiles(self._latency),
                "sync_latency_ms": latency_percentiles(self._sync_latency),
                "latency_hist_ms": latency_histogram(self._latency_hist),
                "bytes": active + sum(s.size for s in self._segments),
                "current_file": self._open.path.name if self._open is not None else None,
                "files": len(self._segments),
                "deleted": list(self._deleted),
                "deleted_total": self._deleted_total,
                "write_failures": self._failures,
                "last_error": self._last_error,
                "salvaged": [r.as_event() for r in self.salvaged],
                "pins": len(self.pins.windows()),
            }

    def segments(self) -> list[Segment]:
        """The finished segments, oldest first (copies)."""
        with self._lock:
            ordered = sorted(self._segments, key=lambda s: (s.opened_ns, s.seq))
            return [Segment(**vars(s)) for s in ordered]

    def close(self) -> Path | None:
        """Finish the current segment (rename ``.mcap.active`` -> ``.mcap``); idempotent."""
        with self._lock:
            if self._closed:
                return None
            self._closed = True
            finished = self._finish(self.clock())
            self._retention()
            return finished

    def __enter__(self) -> SegmentRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
