"""The recorder's segment files by name: ``ROBOT_YYYYmmddTHHMMSS_SEQ.mcap`` (UTC, when it
was opened; a sequence number), and the index of those already in a log directory."""

from __future__ import annotations

import re
from datetime import UTC, datetime
from pathlib import Path

from mcap.reader import make_reader

from agent.retention import Segment
from agent.salvage import ACTIVE

NAME = re.compile(r"^(?P<robot>.+)_(?P<time>\d{8}T\d{6})_(?P<seq>\d+)\.mcap$")
SEQ = re.compile(r"_\d{8}T\d{6}_(?P<seq>\d+)\.mcap")


def safe_id(robot_id: str) -> str:
    """The robot id as it may stand in a file name."""
    return re.sub(r"[^A-Za-z0-9.-]+", "-", robot_id).strip("-") or "robot"


def active_name(log_dir: Path, robot: str, now_ns: int, seq: int) -> Path:
    """The file of a segment opened at ``now_ns`` while it is written (``.mcap.active``)."""
    stamp = datetime.fromtimestamp(now_ns / 1e9, tz=UTC).strftime("%Y%m%dT%H%M%S")
    return log_dir / f"{robot}_{stamp}_{seq:06d}{ACTIVE}"


def opened_and_seq(path: Path) -> tuple[int, int]:
    """When a finished segment was opened (ns) and its sequence number; (0, 0) if unnamed."""
    match = NAME.match(path.name)
    if match is None:
        return 0, 0
    when = datetime.strptime(match["time"], "%Y%m%dT%H%M%S").replace(tzinfo=UTC)
    return int(when.timestamp()) * 1_000_000_000, int(match["seq"])


def last_seq(log_dir: Path) -> int:
    """The highest sequence number of any segment file in ``log_dir`` (0: none)."""
    return max((int(m["seq"]) for p in log_dir.iterdir() if (m := SEQ.search(p.name))), default=0)


def index_existing(log_dir: Path, robot: str) -> list[Segment]:
    """Finished segments of ``robot`` already in ``log_dir``, their ranges from the files'
    summaries."""
    found = []
    for path in sorted(log_dir.glob("*.mcap")):
        match = NAME.match(path.name)
        if not match or match["robot"] != robot:
            continue
        opened, seq = opened_and_seq(path)
        start, end = data_range(path)
        found.append(Segment(path, opened, seq, path.stat().st_size, start, end))
    return found



def data_range(path: Path) -> tuple[int | None, int | None]:
    """First and last log time of a finished file from its summary (None, None if none)."""
    try:
        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()
    except Exception:  # noqa: BLE001 - a damaged file is indexed without a range
        return None, None
    stats = summary.statistics if summary else None
    if stats is None or stats.message_count == 0:
        return None, None
    return stats.message_start_time, stats.message_end_time
