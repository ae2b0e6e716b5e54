"""TEST HARNESS, not the daemon: a process serving ``FleetInterface`` with an in-memory job table.

It lets the tests exercise the Zenoh interface across processes over real loopback TCP until
the real daemon exists (end-to-end tests will then start the daemon instead). Jobs are fake:
a calibration takes ``--job-seconds``, is accepted when its window is at least 30 s and
rejected otherwise; ``arm`` "detects" a manoeuvre after ``--job-seconds``.

    python tests/zenoh_agent_stub.py --robot R --zenoh-config FILE.json5

prints ``ready`` once every key is declared, runs until SIGTERM/SIGINT.
"""

from __future__ import annotations

import argparse
import itertools
import signal
import sys
import threading
from datetime import datetime
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import zenoh  # noqa: E402

from agent.api import FleetInterface, now_iso  # noqa: E402
from agent.requests import TriggerReply, TriggerRequest  # noqa: E402
from agent.zenoh_config import session_config  # noqa: E402

MIN_WINDOW = 30.0
WINDOWS = [{"id": f"w-{k}", "verdict": "consistent"} for k in (3, 2, 1)]  # newest first


def _entry(n: int, accepted: bool, created: str, job: str | None, reasons: list[str]) -> dict:
    return {
        "id": f"cal-{n}",
        "job": job,
        "accepted": accepted,
        "reasons": reasons,
        "parameters": {"wheel_diameter": 0.1522 + n * 1e-4, "wheelbase": 0.5891,
                       "steering_offset": -0.98995, "laser_x": 0.194, "laser_y": 0.0,
                       "laser_yaw": 0.0012},
        "uncertainty": {"wheel_diameter": 2e-5, "wheelbase": 1e-4, "steering_offset": 1e-4,
                        "laser_x": 3e-4, "laser_y": 3e-4, "laser_yaw": 2e-4},
        "created": created,
    }


class Jobs:
    """Fake job table: one job at a time; history newest last internally."""

    def __init__(self, job_seconds: float) -> None:
        self.job_seconds = job_seconds
        self.lock = threading.Lock()
        self.ids = itertools.count(1)
        self.history = [
            _entry(0, True, "2024-01-01T00:00:00+00:00", None, []),
            _entry(1, False, "2024-02-01T00:00:00+00:00", None, ["residual too high"]),
        ]
        self.current: dict | None = self.history[0]
        self.state, self.since = "idle", now_iso()
        self.progress: dict | None = None
        self.job: tuple[str, threading.Event] | None = None
        self.iface: FleetInterface | None = None

    def status(self) -> dict:
        with self.lock:
            return {"state": self.state, "since": self.since,
                    "drivers": {"nav350": {"rate_hz": 8.0, "faults": 0},
                                "can": {"rate_hz": 25.0, "faults": 0}},
                    "progress": self.progress,
                    "calibration": self.current["id"] if self.current else None,
                    "log": "/var/lib/selfcal/logs/segment-0001.mcap",
                    "disk_free": 12_000_000_000, "last_error": None}

    def _set(self, state: str, progress: dict | None) -> None:
        with self.lock:
            if state != self.state:
                self.state, self.since = state, now_iso()
            self.progress = progress
        if self.iface is not None:
            self.iface.publish_status(self.status())

    def on_trigger(self, req: TriggerRequest) -> TriggerReply:
        with self.lock:
            busy = self.job
        if req.action == "cancel":
            if busy is None:
                return TriggerReply(False, "nothing to cancel")
            busy[1].set()
            return TriggerReply(True, f"cancelling {busy[0]}", busy[0])
        if busy is not None:
            return TriggerReply(False, f"busy: {busy[0]} is running")
        if req.action == "apply":
            return self._apply(req.id or "")
        job, stop = f"job-{next(self.ids)}", threading.Event()
        with self.lock:
            self.job = (job, stop)
        threading.Thread(target=self._run, args=(job, req, stop), daemon=True).start()
        return TriggerReply(True, "armed" if req.action == "arm" else "calibrating", job)

    def _apply(self, cal_id: str) -> TriggerReply:
        with self.lock:
            entry = next((e for e in self.history if e["id"] == cal_id), None)
            if entry is None:
                return TriggerReply(False, f"unknown calibration {cal_id!r}")
            if not entry["accepted"]:
                return TriggerReply(False, f"calibration {cal_id} was rejected")
            self.current = entry
        self._set(self.state, None)
        return TriggerReply(True, f"applied {cal_id}", None)

    def _run(self, job: str, req: TriggerRequest, stop: threading.Event) -> None:
        action, seconds = req.action, req.seconds or 150.0
        steps = [("matching", 0.3), ("solving", 0.7)]
        if action == "arm":
            self._set("armed", {"job": job, "action": action, "phase": "waiting for manoeuvre",
                                "fraction": None, "message": ""})
            if stop.wait(self.job_seconds):
                return self._end(job, action, "cancelled")
        for phase, fraction in steps:
            self._set("calibrating", {"job": job, "action": action, "phase": phase,
                                      "fraction": fraction, "message": ""})
            if stop.wait(self.job_seconds / len(steps)):
                return self._end(job, action, "cancelled")
        accepted = seconds >= MIN_WINDOW
        reasons = [] if accepted else [f"window too short: {seconds:g} s < {MIN_WINDOW:g} s"]
        with self.lock:
            entry = _entry(len(self.history), accepted, now_iso(), job, reasons)
            self.history.append(entry)
            if accepted:
                self.current = entry
            self.job = None  # free before anyone hears of the result
        assert self.iface is not None
        self.iface.publish_calibration(entry)
        self._end(job, action, "done" if accepted else "rejected")

    def _end(self, job: str, action: str, phase: str) -> None:
        with self.lock:
            self.job = None
        self._set("idle", {"job": job, "action": action, "phase": phase, "fraction": 1.0,
                           "message": ""})

    def get_current(self) -> dict | None:
        with self.lock:
            return self.current

    def get_history(self, limit: int | None, since: datetime | None) -> list[dict]:
        with self.lock:
            entries = list(reversed(self.history))
        if since is not None:
            entries = [e for e in entries if datetime.fromisoformat(e["created"]) >= since]
        return entries[:limit]


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--robot", required=True)
    p.add_argument("--zenoh-config", type=Path, required=True)
    p.add_argument("--job-seconds", type=float, default=0.4)
    p.add_argument("--max-seconds", type=float, default=3600.0)
    args = p.parse_args()
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    jobs = Jobs(args.job_seconds)
    session = zenoh.open(session_config({"config": args.zenoh_config}))
    try:
        iface = FleetInterface(session, args.robot, on_trigger=jobs.on_trigger,
                               current=jobs.get_current, history=jobs.get_history,
                               max_seconds=args.max_seconds,
                               watch=lambda limit: WINDOWS[:limit])
        jobs.iface = iface
        try:
            iface.publish_status(jobs.status())
            print("ready", flush=True)
            while not stop.wait(1.0):
                iface.publish_status(jobs.status())
        finally:
            iface.close()
    finally:
        session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
