"""What a log holds, for ``selfcal inspect``: topics, rates, gaps, joints, motion, manoeuvres.

Topic statistics come from the raw MCAP records (no decoding; an unfinished file is read
up to its damage); a message's time is its log time. A gap is an interval over
``GAP_FACTOR`` times the topic's median period (the engine's rule). With a robot file the
joints are read as a calibration reads them, driven distance and turning come from the
model's odometry under the initial values, and the agent's own detector runs offline.
Everything in SI units and radians.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader

from agent.times import iso_ns
from agent.windows import find_manoeuvres
from calib.models import get_model
from contract.log import load_log
from contract.mcap_reader import _check_header, log_files

if TYPE_CHECKING:
    from contract.arrays import LogData
    from contract.robotfile import RobotFile

GAP_FACTOR = 5.0
MAX_GAPS_LISTED = 20


def _raw_times(files: list[Path]) -> tuple[dict[str, list[int]], dict[str, str]]:
    """Log times (ns) per topic and each topic's message type, from the raw records."""
    times: dict[str, list[int]] = {}
    types: dict[str, str] = {}
    for path in files:
        _check_header(path)
        schemas: dict[int, str] = {}
        channels: dict[int, str] = {}
        with open(path, "rb") as f:
            try:
                for record in StreamReader(f).records:
                    if isinstance(record, Schema):
                        schemas[record.id] = record.name
                    elif isinstance(record, Channel):
                        channels[record.id] = record.topic
                        types.setdefault(record.topic, schemas.get(record.schema_id, "?"))
                        times.setdefault(record.topic, [])
                    elif isinstance(record, Message) and record.channel_id in channels:
                        times[channels[record.channel_id]].append(record.log_time)
            except Exception:  # noqa: BLE001 - a damaged tail ends the file, as in salvage
                pass
    return times, types


def gaps(stamps_ns: np.ndarray, t0_ns: int) -> list[dict[str, float]]:
    """Intervals over GAP_FACTOR x the median period: start (s from t0) and length (s)."""
    if len(stamps_ns) < 3:
        return []
    dt = np.diff(stamps_ns)
    median = float(np.median(dt))
    if median <= 0:
        return []
    where = np.flatnonzero(dt > GAP_FACTOR * median)
    return [
        {"start_s": (int(stamps_ns[k]) - t0_ns) * 1e-9, "length_s": float(dt[k]) * 1e-9}
        for k in where
    ]


def topic_table(files: list[Path]) -> tuple[list[dict[str, Any]], int, int]:
    """One row per topic (count, rate, first/last, gaps) and the log's first/last time."""
    times, types = _raw_times(files)
    stamps = {t: np.sort(np.asarray(v, dtype=np.int64)) for t, v in times.items() if v}
    if not stamps:
        return [], 0, 0
    t0 = min(int(s[0]) for s in stamps.values())
    t1 = max(int(s[-1]) for s in stamps.values())
    rows = []
    for topic in sorted(times):
        s = stamps.get(topic, np.zeros(0, dtype=np.int64))
        span = (int(s[-1]) - int(s[0])) * 1e-9 if len(s) > 1 else 0.0
        found = gaps(s, t0)
        rows.append({
            "topic": topic,
            "type": types.get(topic, "?"),
            "count": int(len(s)),
            "rate_hz": (len(s) - 1) / span if span > 0 else 0.0,
            "first_s": (int(s[0]) - t0) * 1e-9 if len(s) else None,
            "last_s": (int(s[-1]) - t0) * 1e-9 if len(s) else None,
            "gaps": found[:MAX_GAPS_LISTED],
            "gap_count": len(found),
        })
    return rows, t0, t1


def joint_ranges(log: LogData) -> dict[str, dict[str, float]]:
    """Each joint's min and max (rad) and its net change over the log."""
    j = log.joints
    out = {}
    for k, name in enumerate(j.names):
        q = j.positions[:, k]
        out[name] = {"min": float(q.min()), "max": float(q.max()), "change": float(q[-1] - q[0])}
    return out


def motion(log: LogData, spec: RobotFile) -> dict[str, float]:
    """Distance driven (m, forwards and backwards), turning (rad) under the initial values."""
    model = get_model(spec.model)
    defaults = {
        p.name: p.default for p in spec.model_params.all_parameters() if p.default is not None
    }
    params = {**defaults, **spec.initial}
    q = log.joints.positions
    if len(q) < 2:
        return {"distance": 0.0, "forward": 0.0, "backward": 0.0, "turning": 0.0, "net_turn": 0.0}
    dx, dy, dth = model.increments(q[:-1], q[1:], params)
    step = np.hypot(dx, dy)
    return {
        "distance": float(step.sum()),
        "forward": float(step[dx >= 0].sum()),
        "backward": float(step[dx < 0].sum()),
        "turning": float(np.abs(dth).sum()),
        "net_turn": float(np.sum(dth)),
    }


def manoeuvre_rows(log: LogData, spec: RobotFile, t0: int) -> list[dict[str, Any]]:
    """The detector's manoeuvres: window (s from the log's start, ISO), turns, travel."""
    rows = []
    margin = spec.agent.window_margin_s
    for n, d in enumerate(find_manoeuvres(log, spec), start=1):
        lo, hi = d.window_with_margin(margin)
        rows.append({
            "number": n,
            "start_s": (d.start_ns - t0) * 1e-9,
            "end_s": (d.end_ns - t0) * 1e-9,
            "start": iso_ns(d.start_ns),
            "end": iso_ns(d.end_ns),
            "handedness": d.handedness,
            "direction": d.direction,
            "turn_in": d.turn_in,
            "turn_out": d.turn_out,
            "travel": d.travel,
            "window_start_s": max(lo - t0, 0) * 1e-9,
            "window_end_s": (hi - t0) * 1e-9,
        })
    return rows


def inspect_log(path: Path, spec: RobotFile | None) -> dict[str, Any]:
    """The whole report as one JSON-able dict (see the module docstring)."""
    files = log_files(path)
    rows, t0, t1 = topic_table(files)
    report: dict[str, Any] = {
        "schema": 1,
        "log": str(path),
        "files": [str(f) for f in files],
        "start": iso_ns(t0) if rows else None,
        "end": iso_ns(t1) if rows else None,
        "start_ns": t0,
        "end_ns": t1,
        "duration_s": (t1 - t0) * 1e-9,
        "topics": rows,
    }
    if spec is None:
        return report
    log = load_log(path, spec)
    report["robot"] = {"id": spec.robot_id, "model": spec.model}
    report["warnings"] = list(log.warnings)
    report["joints"] = joint_ranges(log)
    report["motion"] = motion(log, spec)
    found = manoeuvre_rows(log, spec, t0)
    report["manoeuvres"] = found
    report["windows"] = _windows(found, report["duration_s"])
    return report


def _windows(found: list[dict[str, Any]], duration_s: float) -> list[dict[str, Any]]:
    """The windows a calibration could use, each with the calibrate options that pick it."""
    out = [
        {
            "what": f"manoeuvre {m['number']} (plus the margin)",
            "start_s": m["window_start_s"],
            "end_s": min(m["window_end_s"], duration_s),
            "options": ["--manoeuvre", str(m["number"])],
        }
        for m in found
    ]
    out.append({"what": "the whole log", "start_s": 0.0, "end_s": duration_s, "options": []})
    return out
