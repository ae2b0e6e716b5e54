"""The agent daemon: drivers -> recorder and detector; windows -> worker -> gates -> store.

One main loop owns every part; nothing else mutates them. Zenoh callbacks only hand
requests to the loop (and wait a moment for its answer), the calibration runs in its own
low-priority process. Its states, triggers and job phases: ``agent.states``.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agent.detector import Detection, ManoeuvreDetector
from agent.exports import static_frames
from agent.gates import evaluate
from agent.health import DriverHealth, source_alive
from agent.jobs import Job, WorkerProcess
from agent.notify import Notifier, Watchdog
from agent.recorder import SegmentRecorder
from agent.requests import TriggerReply, TriggerRequest
from agent.states import AgentState, Phase, Trigger, WorkerExit, job_phase
from agent.status import job_progress
from agent.store import StateStore, new_id
from agent.times import iso, utc_now
from agent.watch.runner import WatchRunner
from contract.robotfile import RobotFile
from contract.sections import AgentSection
from drivers.source import Source

log = logging.getLogger("selfcal.agent")

LOOP_S = 0.02  # s: how long the loop waits for driver data each turn
STATUS_EVERY_S = 1.0
OUTCOME_SHOWN_S = 10.0  # s an applied/rejected state is shown before recording again
REQUEST_WAIT_S = 2.0  # s a Zenoh callback waits for the loop's answer
READY_TIMEOUT_S = 20.0  # s after which READY=1 is sent even if a driver never delivered


@dataclass
class _Pending:
    """A calibration waiting for its window's data to be on disk."""

    job_id: str
    trigger: str
    start_ns: int
    end_ns: int
    pin: int | None = None  # retention keeps the window's files meanwhile


@dataclass
class _Request:
    request: TriggerRequest
    done: threading.Event = field(default_factory=threading.Event)
    reply: TriggerReply | None = None


class Agent:
    """Compose drivers, recorder, detector, worker, gates, store and the fleet interface."""

    def __init__(
        self,
        spec: RobotFile,
        robot_file: Path,
        settings: AgentSection,
        sources: Sequence[Source],
        *,
        fleet: Callable[[Agent], Any] | None = None,
        notifier: Notifier | None = None,
        clock_ns: Callable[[], int] = time.time_ns,
    ) -> None:
        self.spec = spec
        self.robot_file = Path(robot_file).resolve()
        self.settings = settings
        self.clock_ns = clock_ns
        self.started = time.monotonic()
        # The recorder first: it salvages what a crash left before anything else runs.
        self.recorder = SegmentRecorder(
            settings.log_dir,
            spec.robot_id,
            segment_s=settings.segment_s,
            flush_s=settings.flush_s,
            disk_budget_bytes=int(settings.disk_budget_mb * 1024 * 1024),
        )
        self.store = StateStore(settings.state_dir, spec)
        self.sources = list(sources)
        self.health = {s.name: DriverHealth(s.name) for s in self.sources}
        self.joint_names = spec.joint_names()
        self.detector = self._new_detector()
        self.notifier = notifier or Notifier()
        self.watchdog = Watchdog(self.notifier)
        self.state, self.since = AgentState.STARTING, utc_now()
        self.last_error: str | None = None
        self.armed: tuple[str, str] | None = None  # (job id, trigger) of an armed detector
        self.pending: _Pending | None = None
        self.worker: WorkerProcess | None = None
        self.worker_pin: int | None = None
        self.outcome_until = 0.0
        self.last_outcome: dict[str, Any] | None = None
        self.ready = False
        self._requests: queue.Queue[_Request] = queue.Queue()
        self._last_status = 0.0
        for problem in self.store.problems:
            self._error(f"{problem.path.name}: {problem.reason}; using the robot file's values")
        self._publish_transform()
        self.watch = WatchRunner(self)
        self.fleet = fleet(self) if fleet else None
        if settings.calibrate_on_startup:
            self.armed = (new_id(), Trigger.STARTUP)
            log.info("calibrate_on_startup: waiting for the calibration manoeuvre")

    # ------------------------------------------------------------------ parts

    def _new_detector(self) -> ManoeuvreDetector:
        return ManoeuvreDetector(self.spec.model, self.store.initial(), self.settings.detector)

    def _publish_transform(self) -> None:
        self.recorder.set_static_transforms(static_frames(self.spec, self.store.initial()))

    def _error(self, message: str) -> None:
        self.last_error = message
        log.error("%s", message)
        self.recorder.event("error", message=message)

    def _set_state(self, state: AgentState) -> None:
        if state == self.state:
            return
        log.info("state %s -> %s", self.state, state)
        self.recorder.event("state", old=self.state, new=state)
        self.state, self.since = state, utc_now()
        self.notifier.status(self._status_line())
        self.publish_status()

    # ------------------------------------------------------------------ requests

    def submit(self, request: TriggerRequest) -> TriggerReply:
        """Called from a Zenoh callback thread: the loop answers within a moment."""
        item = _Request(request)
        self._requests.put(item)
        if not item.done.wait(REQUEST_WAIT_S) or item.reply is None:
            return TriggerReply(False, "the agent is busy; try again", None)
        return item.reply

    def _handle(self, request: TriggerRequest) -> TriggerReply:
        busy = self.worker is not None or self.pending is not None
        if request.action == "calibrate":
            if busy:
                return TriggerReply(False, f"a calibration is already running ({self._job()})")
            assert request.seconds is not None
            now = self.clock_ns()
            job = new_id()
            start = now - int(request.seconds * 1e9)
            self.pending = _Pending(job, Trigger.REQUEST, start, now, self.recorder.pin(start, now))
            return TriggerReply(True, f"calibrating the last {request.seconds:g} s", job)
        if request.action == "arm":
            if self.armed is not None:
                return TriggerReply(True, "already waiting for the manoeuvre", self.armed[0])
            self.armed = (new_id(), Trigger.REQUEST)
            self.detector = self._new_detector()
            self.recorder.event("armed", job=self.armed[0])
            return TriggerReply(True, "waiting for the calibration manoeuvre", self.armed[0])
        if request.action == "cancel":
            if self.worker is not None or self.pending is not None:
                running = self._job()
                self._cancel_job("cancelled by request")
                return TriggerReply(True, "calibration cancelled", running)
            if self.armed is not None:
                job, self.armed = self.armed[0], None
                return TriggerReply(True, "no longer waiting for the manoeuvre", job)
            return TriggerReply(False, "nothing to cancel", None)
        if request.action == "apply":
            assert request.id is not None
            entry = self.store.entry(request.id)
            if entry is None and (reply := self.watch.apply_window(request.id, busy)):
                return reply  # a drift watch window's id
            if entry is None:
                return TriggerReply(False, f"no calibration with id {request.id!r}", None)
            if not entry.get("accepted"):
                return TriggerReply(False, f"calibration {request.id} was not accepted", None)
            if busy:
                return TriggerReply(False, f"a calibration is running ({self._job()})", None)
            self._apply(entry, Trigger.REQUEST)
            return TriggerReply(True, f"calibration {request.id} applied", request.id)
        return TriggerReply(False, f"unknown action {request.action!r}", None)

    def _job(self) -> str | None:
        if self.worker is not None:
            return self.worker.job.id
        return self.pending.job_id if self.pending else None

    # ------------------------------------------------------------------ calibration

    def _on_detection(self, detection: Detection) -> None:
        log.info(
            "manoeuvre detected: %s, %.1f + %.1f turns, %.1f m",
            detection.handedness,
            detection.turn_in / (2 * np.pi),
            detection.turn_out / (2 * np.pi),
            detection.travel,
        )
        self.recorder.event(
            "detection",
            start_ns=detection.start_ns,
            end_ns=detection.end_ns,
            handedness=detection.handedness,
            turn_in=detection.turn_in,
            turn_out=detection.turn_out,
            travel=detection.travel,
        )
        if self.worker is not None or self.pending is not None:
            self._error("manoeuvre detected while a calibration runs: ignored")
            return
        job, trigger = self.armed if self.armed else (new_id(), Trigger.MANOEUVRE)
        self.armed = None
        start, end = detection.window_with_margin(self.settings.window_margin_s)
        self.pending = _Pending(job, trigger, start, end, self.recorder.pin(start, end))

    def _launch(self, pending: _Pending) -> None:
        self.recorder.seal()
        files = self.recorder.files_for_window(pending.start_ns, pending.end_ns)
        self.pending = None
        self.worker_pin = pending.pin
        if self.worker_pin is None:
            self.worker_pin = self.recorder.pin(pending.start_ns, pending.end_ns)
        if not files:
            self._finish_job(pending, None, 2, "no recorded data in the window")
            return
        job = Job(
            id=pending.job_id,
            robot_file=self.robot_file,
            logs=tuple(files),
            start_ns=pending.start_ns,
            end_ns=pending.end_ns,
            initial=self.store.initial(),
            trigger=pending.trigger,
            dir=self.settings.state_dir / "jobs",
        )
        self.recorder.event("calibrating", job=job.id, files=[str(f) for f in files])
        log.info("calibrating %s over %d log file(s)", job.id, len(files))
        self.worker = WorkerProcess(job, self.settings.worker_nice, self.settings.worker_timeout_s)

    def _cancel_job(self, reason: str) -> None:
        if self.worker is not None:
            worker, self.worker = self.worker, None
            worker.cancel()
            job = worker.job
            pending = _Pending(job.id, job.trigger, job.start_ns, job.end_ns)
            self._finish_job(pending, None, WorkerExit.CANCELLED, reason, job.logs)
        elif self.pending is not None:
            pending, self.pending = self.pending, None
            self.worker_pin = pending.pin
            self._finish_job(pending, None, WorkerExit.CANCELLED, reason)

    def _poll_worker(self) -> None:
        if self.worker is None:
            return
        code = self.worker.poll()
        if code is None:
            return
        worker, self.worker = self.worker, None
        job = worker.job
        result = worker.result()
        error = None if result is None else result.get("error")
        if result is None and code == WorkerExit.OK:
            error = "the calibration worker's result file is missing or not a JSON object"
        elif result is None:
            error = f"the calibration worker died (exit {code}): {worker.output_tail(500)}"
        pending = _Pending(job.id, job.trigger, job.start_ns, job.end_ns)
        self._finish_job(pending, result, code, error, job.logs)

    def _finish_job(
        self,
        pending: _Pending,
        result: dict[str, Any] | None,
        code: int,
        error: str | None,
        logs: Sequence[Path] = (),
    ) -> None:
        if self.worker_pin is not None:
            self.recorder.unpin(self.worker_pin)
            self.worker_pin = None
        body = {k: v for k, v in (result or {}).items() if k not in ("exit", "error")}
        if code == WorkerExit.OK and result is not None:
            reasons = evaluate(body, self.store.current, self.settings.gates)
        else:
            reasons = [error or f"calibration failed (exit {code})"]
        entry = {
            **body,
            "id": pending.job_id,
            "job": pending.job_id,
            "accepted": not reasons,
            "reasons": reasons,
            "trigger": pending.trigger,
            "window": {"start_ns": pending.start_ns, "end_ns": pending.end_ns},
            "logs": [str(p) for p in logs],
            "created": iso(utc_now()),
        }
        self.store.record(entry)
        self.recorder.event(
            "result", job=pending.job_id, accepted=entry["accepted"], reasons=reasons
        )
        if entry["accepted"]:
            self._apply(entry, pending.trigger)
            log.info("calibration %s accepted and applied", pending.job_id)
        else:
            log.warning("calibration %s rejected: %s", pending.job_id, "; ".join(reasons))
        if self.fleet is not None:
            self.fleet.publish_calibration(entry)
        self.outcome_until = time.monotonic() + OUTCOME_SHOWN_S
        phase = job_phase(entry["accepted"], code)
        self.last_outcome = {"job": pending.job_id, "action": "calibrate", "phase": phase,
                             "message": "; ".join(reasons)}
        self._set_state(AgentState.APPLIED if entry["accepted"] else AgentState.REJECTED)

    def _apply(self, entry: dict[str, Any], by: str) -> None:
        self.store.apply(entry, by)
        self.detector = self._new_detector()
        self._publish_transform()
        self.recorder.event("applied", id=entry["id"], by=by)
        self.watch.reset()

    def apply_entry(self, entry: dict[str, Any], by: str) -> None:
        """Record a new accepted history entry (an applied drift), put it in force, tell."""
        self.store.record(entry)
        self._apply(entry, by)
        if self.fleet is not None:
            self.fleet.publish_calibration(entry)

    # ------------------------------------------------------------------ the loop

    def _drain(self) -> None:
        for source in self.sources:
            messages = source.read(timeout=LOOP_S / max(len(self.sources), 1))
            received = self.clock_ns()
            self.health[source.name].delivered(len(messages))
            for msg in messages:
                self.recorder.write(msg, received)
                if msg.topic == self.spec.topics.joints:
                    self._feed_detector(msg.message, msg.stamp_ns)

    def _feed_detector(self, message: dict[str, Any], stamp_ns: int) -> None:
        names = list(message.get("name", ()))
        try:
            positions = np.array([message["position"][names.index(n)] for n in self.joint_names])
        except (ValueError, IndexError, KeyError):
            return
        self.watch.feed(stamp_ns, positions)
        detection = self.detector.feed(stamp_ns, positions)
        if detection is not None:
            self._on_detection(detection)

    def _faults(self) -> dict[str, str]:
        faults = {}
        for source in self.sources:
            fault = self.health[source.name].check(self.started, source_alive(source))
            if fault:
                faults[source.name] = fault
        return faults

    def _next_state(self, faults: dict[str, str]) -> AgentState:
        if self.worker is not None or self.pending is not None:
            return AgentState.CALIBRATING
        shown = (AgentState.APPLIED, AgentState.REJECTED)
        if self.state in shown and time.monotonic() < self.outcome_until:
            return self.state
        if not any(h.messages for h in self.health.values()):
            return AgentState.WAITING_FOR_DATA
        if faults:
            return AgentState.FAULT
        if self.detector.progress.get("phase", Phase.IDLE) != Phase.IDLE:
            return AgentState.MANOEUVRE
        return AgentState.RECORDING

    def step(self) -> None:
        """One turn of the main loop."""
        self._drain()
        self.recorder.tick()
        while True:
            try:
                item = self._requests.get_nowait()
            except queue.Empty:
                break
            try:
                item.reply = self._handle(item.request)
            except Exception as exc:  # noqa: BLE001 - a request never stops the agent
                log.exception("request %s failed", item.request)
                item.reply = TriggerReply(False, f"internal error: {exc}", None)
            item.done.set()
        if self.pending is not None and self.clock_ns() >= self.pending.end_ns + int(
            self.settings.flush_s * 2e9
        ):
            self._launch(self.pending)
        self._poll_worker()
        self.watch.step()
        faults = self._faults()
        self._set_state(self._next_state(faults))
        self._maybe_ready()
        healthy = all(source_alive(s) for s in self.sources)
        self.watchdog.maybe_ping(healthy)
        if time.monotonic() - self._last_status >= STATUS_EVERY_S:
            self.publish_status()

    def _maybe_ready(self) -> None:
        if self.ready:
            return
        delivered = all(h.messages for h in self.health.values())
        if delivered or time.monotonic() - self.started > READY_TIMEOUT_S:
            self.ready = True
            self.notifier.ready()
            self.recorder.event("ready", drivers_delivering=delivered)
            log.info("ready (%s)", "all drivers deliver" if delivered else "some drivers silent")

    def run(self, stop: threading.Event) -> int:
        """Start the drivers and loop until ``stop`` is set; close the log and return 0."""
        for source in self.sources:
            source.start()
        self._set_state(AgentState.WAITING_FOR_DATA)
        try:
            while not stop.is_set():
                self.step()
        finally:
            self.shutdown()
        return 0

    def shutdown(self) -> None:
        self.notifier.stopping()
        self._set_state(AgentState.STOPPING)
        if self.worker is not None or self.pending is not None:
            self._cancel_job("the agent stopped")
        self.watch.close()
        for source in self.sources:
            try:
                source.stop()
            except Exception:  # noqa: BLE001 - stop every other source all the same
                log.exception("stopping %s failed", source.name)
        self._drain_after_stop()
        self.recorder.close()
        if self.fleet is not None:
            self.fleet.close()

    def _drain_after_stop(self) -> None:
        for source in self.sources:
            received = self.clock_ns()
            for msg in source.read(timeout=0.0):
                self.recorder.write(msg, received)

    # ------------------------------------------------------------------ status

    def status(self) -> dict[str, Any]:
        """The status the fleet sees (``selfcal/R/status``): state, progress, drivers, log."""
        progress = job_progress(self)
        stats = {s.name: s.stats() for s in self.sources}
        rec = self.recorder.stats()
        current = self.store.current
        return {
            "state": self.state,
            "since": iso(self.since),
            "armed": self.armed is not None,
            "drivers": {n: h.to_json(stats.get(n, {})) for n, h in self.health.items()},
            "progress": progress,
            "calibration": current.get("id") if current else None,
            "log": rec.get("current_file"),
            "recorder": rec,
            "disk_free": self.recorder.disk_free_bytes(),
            "last_error": self.last_error,
            "watch": self.watch.status(),
        }

    def _status_line(self) -> str:
        current = self.store.current
        cal = current.get("id") if current else "none"
        return f"{self.state}; calibration {cal}" + (
            f"; last error: {self.last_error}" if self.last_error else ""
        )

    def publish_status(self) -> None:
        self._last_status = time.monotonic()
        if self.fleet is not None:
            try:
                self.fleet.publish_status(self.status())
            except Exception:  # noqa: BLE001 - the fleet link never stops the agent
                log.exception("publishing the status failed")
