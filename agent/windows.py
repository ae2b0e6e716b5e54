"""Calibration windows of a recorded log: manoeuvres found offline, and user-given times.

``find_manoeuvres`` runs the agent's own online detector over a log's joint samples, in
order, as the daemon would have seen them (the robot file's initial values and
``[agent.detector]`` thresholds). ``parse_instant`` reads a ``--start``/``--end`` value:
seconds from the log's start, or an ISO-8601 UTC instant. ``Window`` is what a calibration
of part of a log records in its provenance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from agent.detector import ManoeuvreDetector
from agent.provenance import data_span
from agent.times import iso_ns, parse_iso

if TYPE_CHECKING:
    from agent.detector import Detection
    from contract.arrays import LogData
    from contract.robotfile import RobotFile


class WindowError(ValueError):
    """A window option that cannot be used; the message names the option and the value."""


@dataclass(frozen=True)
class Window:
    """Part of a log to calibrate (data clock, ns), and how it was chosen."""

    start_ns: int
    end_ns: int
    source: str  # "options" (--start/--end) or "manoeuvre"
    manoeuvre: int | None = None  # the 1-based manoeuvre number, when chosen by one

    def to_json(self, log_start_ns: int) -> dict[str, Any]:
        out: dict[str, Any] = {
            "source": self.source,
            "start_ns": self.start_ns,
            "end_ns": self.end_ns,
            "start": iso_ns(self.start_ns),
            "end": iso_ns(self.end_ns),
            "start_s": (self.start_ns - log_start_ns) * 1e-9,
            "end_s": (self.end_ns - log_start_ns) * 1e-9,
        }
        if self.manoeuvre is not None:
            out["manoeuvre"] = self.manoeuvre
        return out


def find_manoeuvres(log: LogData, spec: RobotFile) -> list[Detection]:
    """Every manoeuvre the agent's detector finds in ``log``'s joints, in time order."""
    detector = ManoeuvreDetector(spec.model, spec.initial, spec.agent.detector)
    found: list[Detection] = []
    joints = log.joints
    for stamp, q in zip(joints.stamps_ns, joints.positions, strict=True):
        hit = detector.feed(int(stamp), q)
        if hit is not None:
            found.append(hit)
    last = detector.finish()
    if last is not None:
        found.append(last)
    return found


def parse_instant(text: str, log_start_ns: int, option: str) -> int:
    """``text`` as ns on the data clock: seconds from the log's start, or ISO-8601 UTC."""
    value = text.strip()
    try:
        seconds = float(value)
    except ValueError:
        seconds = None
    if seconds is not None:
        if not math.isfinite(seconds) or seconds < 0:
            raise WindowError(f"{option} {text!r}: seconds from the log's start must be >= 0")
        return log_start_ns + int(round(seconds * 1e9))
    try:
        when = parse_iso(value)
    except ValueError:
        raise WindowError(
            f"{option} {text!r}: neither seconds from the log's start nor an ISO-8601 UTC "
            "time (e.g. 2026-01-31T12:00:05Z)"
        ) from None
    return int(round(when.timestamp() * 1e6)) * 1000


def choose_window(
    log: LogData,
    spec: RobotFile,
    *,
    start: str | None = None,
    end: str | None = None,
    manoeuvre: int | None = None,
) -> Window | None:
    """The window the options ask for (None: the whole log); WindowError when unusable."""
    if manoeuvre is not None and (start is not None or end is not None):
        raise WindowError("--manoeuvre cannot be combined with --start or --end")
    log_start, log_end = data_span(log)
    if manoeuvre is not None:
        found = find_manoeuvres(log, spec)
        if not found:
            raise WindowError(
                f"--manoeuvre {manoeuvre}: the detector finds no manoeuvre in this log "
                "(selfcal inspect shows what it sees)"
            )
        if not 1 <= manoeuvre <= len(found):
            raise WindowError(
                f"--manoeuvre {manoeuvre}: the log has {len(found)} manoeuvre(s), "
                f"numbered 1..{len(found)}"
            )
        lo, hi = found[manoeuvre - 1].window_with_margin(spec.agent.window_margin_s)
        return Window(max(lo, log_start), min(hi, log_end), "manoeuvre", manoeuvre)
    if start is None and end is None:
        return None
    lo = log_start if start is None else parse_instant(start, log_start, "--start")
    hi = log_end if end is None else parse_instant(end, log_start, "--end")
    span = f"the log runs 0..{(log_end - log_start) * 1e-9:.1f} s ({iso_ns(log_start)} .. " \
        f"{iso_ns(log_end)})"
    if lo >= log_end or hi <= log_start:
        raise WindowError(f"the window lies outside the log; {span}")
    if hi <= lo:
        raise WindowError(f"--end must be after --start; {span}")
    return Window(max(lo, log_start), min(hi, log_end), "options")


def window_data(log: LogData, window: Window) -> LogData:
    """The part of ``log`` in ``window``; WindowError when it holds too little to read."""
    part = log.between(window.start_ns, window.end_ns)
    if len(part.joints.stamps_ns) < 2:
        raise WindowError(
            f"the window {iso_ns(window.start_ns)} .. {iso_ns(window.end_ns)} holds "
            f"{len(part.joints.stamps_ns)} joint sample(s)"
        )
    streams = [("scans", part.scans), ("laser poses", part.poses)]
    streams += [(f"scans of laser {n}", s) for n, s in part.lasers.items()]
    for name, stream in streams:
        if stream is not None and len(stream.stamps_ns) < 2:
            raise WindowError(
                f"the window {iso_ns(window.start_ns)} .. {iso_ns(window.end_ns)} holds "
                f"{len(stream.stamps_ns)} {name}"
            )
    return part
