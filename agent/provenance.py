"""Where a result came from: selfcal version, inputs and their hashes, data and run times."""

from __future__ import annotations

import hashlib
from datetime import UTC, datetime
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import TYPE_CHECKING, Any

from agent.times import iso, iso_ns

if TYPE_CHECKING:  # --version reads selfcal_version() and must not import numpy
    from contract.arrays import LogData
    from contract.robotfile import RobotFile

PACKAGE_VERSION = "0.1.0"  # pyproject's version, for a tree that is not installed


def selfcal_version() -> str:
    """The installed selfcal version (importlib.metadata), else the source tree's."""
    try:
        return version("selfcal")
    except PackageNotFoundError:
        return PACKAGE_VERSION


def sha256_of(path: str | Path) -> str:
    """SHA-256 (hex) of a file, or of a directory's .mcap files in name order."""
    path = Path(path)
    files = sorted(path.glob("*.mcap")) if path.is_dir() else [path]
    digest = hashlib.sha256()
    for file in files:
        with open(file, "rb") as f:
            while chunk := f.read(1 << 20):
                digest.update(chunk)
    return digest.hexdigest()


def data_span(log: LogData) -> tuple[int, int]:
    """First and last stamp (ns) of the joints, scans and laser poses in ``log``."""
    stamps = [log.joints.stamps_ns]
    for stream in (log.scans, log.poses, *log.lasers.values()):
        if stream is not None and len(stream.stamps_ns):
            stamps.append(stream.stamps_ns)
    return min(int(s[0]) for s in stamps), max(int(s[-1]) for s in stamps)


def provenance(
    log_path: str | Path,
    robot_path: str | Path,
    spec: RobotFile,
    log: LogData,
    started: datetime,
    finished: datetime | None = None,
    settings: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The result JSON's ``provenance`` object (times UTC ISO-8601 and ns, SI units, rad)."""
    start_ns, end_ns = data_span(log)
    finished = finished or datetime.now(UTC)
    out: dict[str, Any] = {
        "selfcal_version": selfcal_version(),
        "log": {"path": str(Path(log_path).absolute()), "sha256": sha256_of(log_path)},
        "robot_file": {
            "path": str(Path(robot_path).absolute()),
            "sha256": sha256_of(robot_path),
        },
        "initial": dict(spec.initial),
        "bounds": dict(spec.bounds),
        "data": {
            "start": iso_ns(start_ns),
            "end": iso_ns(end_ns),
            "start_ns": start_ns,
            "end_ns": end_ns,
            "duration_s": (end_ns - start_ns) * 1e-9,
        },
        "run": {"started": iso(started), "finished": iso(finished)},
    }
    if settings is not None:
        out["settings"] = settings
    return out
