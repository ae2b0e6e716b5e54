"""Turn the recorder's unfinished segments (``*.mcap.active``, left by a crash) into valid MCAP.

Every complete chunk of the unfinished file is copied, record by record (schemas, channels,
messages: no decoding), into a new file written atomically (``.mcap.tmp``, fsync, rename),
then the ``.active`` is deleted. A file with nothing recoverable is kept as ``.mcap.damaged``,
never silently deleted. Run before anything else writes into the log directory.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from contract.files import atomic_path, fsync_dir

ACTIVE = ".mcap.active"
DAMAGED = ".mcap.damaged"
TMP = ".mcap.tmp"


@dataclass(frozen=True)
class SalvageReport:
    """What salvaging one ``.active`` file gave: ``output`` is None when nothing was recovered."""

    source: Path
    output: Path | None
    messages: int
    start_ns: int | None
    end_ns: int | None
    reason: str  # why reading stopped (the damage), "" at a clean end of file

    def as_event(self) -> dict[str, object]:
        return {
            "file": self.source.name,
            "output": self.output.name if self.output else None,
            "messages": self.messages,
            "start_ns": self.start_ns,
            "end_ns": self.end_ns,
            "reason": self.reason,
        }


def final_name(active: Path) -> Path:
    """``x.mcap.active`` -> ``x.mcap``."""
    return active.with_name(active.name[: -len(ACTIVE)] + ".mcap")


def _records(path: Path, stop: list[str]) -> Iterator[Schema | Channel | Message]:
    """Schemas, channels and messages of every complete chunk, in file order."""
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f, validate_crcs=True).records:
                if isinstance(record, Schema | Channel | Message):
                    yield record
        except Exception as exc:  # noqa: BLE001 - any damage ends the salvage
            stop.append(f"{type(exc).__name__}: {exc}".rstrip(": "))


def salvage_file(active: Path) -> SalvageReport:
    """Rewrite one unfinished segment into ``<name>.mcap``; see the module docstring."""
    output = final_name(active)
    tmp = active.with_name(output.name[: -len(".mcap")] + TMP)
    stop: list[str] = []
    try:
        with atomic_path(output, tmp) as path, open(path, "wb") as f:
            count, start, end = _copy(active, f, stop)
            if count == 0:
                raise _NothingToSalvage
    except _NothingToSalvage:
        damaged = active.with_name(output.name + ".damaged")
        os.replace(active, damaged)
        fsync_dir(active.parent)
        return SalvageReport(active, None, 0, None, None, stop[0] if stop else "no messages")
    active.unlink()
    fsync_dir(active.parent)
    return SalvageReport(active, output, count, start, end, stop[0] if stop else "")


class _NothingToSalvage(Exception):
    """Not one complete message: no file is written."""


def _copy(active: Path, f: BinaryIO, stop: list[str]) -> tuple[int, int | None, int | None]:
    """Copy every complete record of ``active`` into ``f``; (messages, first, last log time)."""
    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    count: int = 0
    start: int | None = None
    end: int | None = None
    writer = Writer(f, compression=CompressionType.ZSTD)
    writer.start(profile="ros2", library="selfcal salvage")
    for record in _records(active, stop):
        if isinstance(record, Schema):
            if record.id not in schema_ids:
                schema_ids[record.id] = writer.register_schema(
                    record.name, record.encoding, record.data
                )
        elif isinstance(record, Channel):
            if record.id not in channel_ids:
                channel_ids[record.id] = writer.register_channel(
                    record.topic,
                    record.message_encoding,
                    schema_ids.get(record.schema_id, 0),
                    dict(record.metadata),
                )
        elif record.channel_id in channel_ids:
            writer.add_message(
                channel_ids[record.channel_id],
                record.log_time,
                record.data,
                record.publish_time,
                record.sequence,
            )
            count += 1
            start = record.log_time if start is None else min(start, record.log_time)
            end = record.log_time if end is None else max(end, record.log_time)
    writer.finish()
    return count, start, end


def salvage_active(log_dir: Path, skip: Path | None = None) -> list[SalvageReport]:
    """Salvage every ``*.mcap.active`` in ``log_dir`` (but ``skip``), oldest name first.

    Leftover ``.mcap.tmp`` files (a salvage that was itself interrupted; its ``.active`` is
    still there) are removed first.
    """
    log_dir = Path(log_dir)
    for tmp in sorted(log_dir.glob("*" + TMP)):
        tmp.unlink(missing_ok=True)
    reports = []
    for path in sorted(log_dir.glob("*" + ACTIVE)):
        if path == skip:
            continue
        try:
            reports.append(salvage_file(path))
        except OSError as exc:  # no room for the copy: keep the .active for the next try
            tmp = path.with_name(final_name(path).name[: -len(".mcap")] + TMP)
            tmp.unlink(missing_ok=True)
            reports.append(SalvageReport(path, None, 0, None, None, f"not salvaged yet: {exc}"))
    return reports
