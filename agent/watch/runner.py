"""The drift watch on the daemon's loop: windows -> watch worker -> verdict -> confirmation.

``WatchRunner(agent)`` is fed every joint sample (``feed``) and stepped every loop turn
(``step``). When a window is due (by the agent's clock) it waits for the window's joint
samples, which a busy computer delivers late but with their own stamps: until a sample
stamped at or after the window's end has been fed, at most ``LATE_S``. Then it checks the
motion in it (too little: an ``insufficient`` verdict), waits until its data is on disk,
and calibrates it in a low-priority worker of its own, starting from the calibration in
force; windows that pass while the worker is busy wait for it in order (the newest
``BACKLOG``: a computer too busy for long drops the oldest).
A manoeuvre or
requested calibration always goes first: while one is pending or running no watch worker
runs (a running one is cancelled; its window is dropped). Each judged window is stored,
written to the event stream, and fed to the confirmer; a confirmed drift is announced
(journal warning, ``selfcal/R/drift``) and in mode ``auto`` applied when it passes the
agent's gates (history trigger ``drift``). A new calibration in force resets the watch.
"""

from __future__ import annotations

import logging
import shutil
from collections import deque
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from agent.gates import evaluate
from agent.jobs import Job, WorkerProcess
from agent.requests import TriggerReply
from agent.states import Trigger
from agent.store import new_id
from agent.times import iso, utc_now
from agent.watch.confirm import Confirmed, Confirmer, window_of
from agent.watch.judge import DRIFT, INSUFFICIENT, judge
from agent.watch.store import WatchStore
from agent.watch.windows import Motion, Planner

if TYPE_CHECKING:
    from agent.daemon import Agent

log = logging.getLogger("selfcal.agent.watch")
TRIGGER = Trigger.DRIFT  # the history trigger of an applied drift
LATE_S = 30.0  # s a window's joint samples may come late and still count (a busy computer)
BACKLOG = 4  # windows waiting for the worker at most: one window length at the default spacing


class WatchRunner:
    """Schedule, run and judge watch windows for one agent."""

    def __init__(self, agent: Agent) -> None:
        self.agent = agent
        self.section = agent.settings.watch
        self.store = WatchStore(agent.settings.state_dir, self.section.keep)
        self.jobs_dir = agent.settings.state_dir / "watch-jobs"
        shutil.rmtree(self.jobs_dir, ignore_errors=True)  # what a crash left
        keep = self.section.window_s + 2 * self.section.every_s + 10.0
        self.motion = Motion(agent.spec.model, agent.store.initial(), keep)
        self.planner = Planner(self.section, agent.clock_ns())
        self.confirmer = Confirmer(self.section)
        self.due: deque[tuple[int, int]] = deque()  # windows waiting for their samples
        self.queued: tuple[int, int] | None = None  # the next window to calibrate
        self.queued_at = 0  # agent clock (ns) at which its samples were in (then: flush)
        self.backlog: deque[tuple[tuple[int, int], int]] = deque(maxlen=BACKLOG - 1)  # after it
        self.worker: WorkerProcess | None = None
        self.pin: int | None = None
        self.last: dict[str, Any] | None = None
        self.drift: dict[str, Any] | None = None  # the confirmed drift announced

    @property
    def on(self) -> bool:
        return self.section.mode != "off"

    # ------------------------------------------------------------------ the loop

    def feed(self, stamp_ns: int, positions: Any) -> None:
        if self.on:
            self.motion.feed(stamp_ns, positions)

    def step(self) -> None:
        if not self.on:
            return
        agent = self.agent
        first = agent.worker is not None or agent.pending is not None
        if first:
            if self.worker is not None:
                self._cancel("a manoeuvre or requested calibration goes first")
            self.queued = None
            self.backlog.clear()
            self.due.clear()
        self._poll()
        now = agent.clock_ns()
        window = self.planner.due(now)
        if window is not None and not first:
            self.due.append(window)
        while self.due and (self.motion.arrived(self.due[0][1])
                            or now >= self.due[0][1] + int(LATE_S * 1e9)):
            window = self.due.popleft()
            travel, turn = self.motion.between(*window)
            short = self.planner.shortfall(travel, turn)
            if short:
                self._judged(window, {}, INSUFFICIENT, reasons=short)
            elif self.queued is None:
                self.queued, self.queued_at = window, max(now, window[1])
            else:
                self.backlog.append((window, max(now, window[1])))
        flushed = self.queued is not None and now >= self.queued_at + int(
            agent.settings.flush_s * 2e9
        )
        if flushed and self.worker is None and not first:
            assert self.queued is not None
            self._launch(self.queued)
            self.queued = None
            if self.backlog:
                self.queued, self.queued_at = self.backlog.popleft()

    def reset(self) -> None:
        """A new calibration is in force: judge against it from now on, from fresh data."""
        self._cancel("a new calibration is in force")
        self.queued = None
        self.backlog.clear()
        self.due.clear()
        self.confirmer.reset()
        self.drift = None
        self.motion.params.update(self.agent.store.initial())
        self.planner.reset(self.agent.clock_ns())

    def close(self) -> None:
        self._cancel("the agent stopped")

    # ------------------------------------------------------------------ the worker

    def _launch(self, window: tuple[int, int]) -> None:
        agent = self.agent
        agent.recorder.seal()
        files = agent.recorder.files_for_window(*window)
        if not files:
            self._judged(window, {}, INSUFFICIENT, reasons=["no recorded data in the window"])
            return
        self.pin = agent.recorder.pin(*window)
        job = Job(
            id=new_id(),
            robot_file=agent.robot_file,
            logs=tuple(files),
            start_ns=window[0],
            end_ns=window[1],
            initial=agent.store.initial(),
            trigger=Trigger.WATCH,
            dir=self.jobs_dir,
        )
        settings = agent.settings
        self.worker = WorkerProcess(job, settings.worker_nice, settings.worker_timeout_s)

    def _release(self) -> None:
        if self.pin is not None:
            self.agent.recorder.unpin(self.pin)
            self.pin = None
        worker, self.worker = self.worker, None
        if worker is not None:
            job = worker.job
            for path in (job.job_file, job.result_file, job.progress_file, job.output_file):
                path.unlink(missing_ok=True)

    def _cancel(self, reason: str) -> None:
        if self.worker is not None:
            log.info("watch window %s dropped: %s", self.worker.job.id, reason)
            self.worker.cancel()
            self._release()

    def _poll(self) -> None:
        if self.worker is None:
            return
        code = self.worker.poll()
        if code is None:
            return
        job = self.worker.job
        result = self.worker.result()
        if result is None:
            result = {"error": f"the watch worker died (exit {code}): "
                      f"{self.worker.output_tail(300)}"}
        self._release()
        self._judge((job.start_ns, job.end_ns), result, job.id, job.initial)

    # ------------------------------------------------------------------ verdicts

    def _judge(
        self, window: tuple[int, int], result: dict[str, Any], job_id: str,
        in_force: Mapping[str, float],
    ) -> None:
        current = self.agent.store.current
        sigma = (current or {}).get("uncertainty") or {}
        max_rejected = self.agent.settings.gates.max_rejected_fraction
        j = judge(result, in_force, sigma, self.section, max_rejected, current)
        body = {k: v for k, v in result.items() if k not in ("exit", "report")}
        self._judged(window, body, j.verdict, z=j.z, drifted=list(j.drifted),
                     reasons=list(j.reasons), entry_id=job_id, z_joint=j.z_joint)

    def _judged(
        self, window: tuple[int, int], body: dict[str, Any], verdict: str, *,
        z: dict[str, float] | None = None, drifted: list[str] | None = None,
        reasons: list[str] | None = None, entry_id: str | None = None,
        z_joint: float | None = None,
    ) -> None:
        current = self.agent.store.current
        entry = {
            **body,
            "id": entry_id or new_id(),
            "window": {"start_ns": window[0], "end_ns": window[1]},
            "in_force": current.get("id") if current else "robot_file",
            "z": z or {},
            "z_joint": z_joint,
            "verdict": verdict,
            "drifted": drifted or [],
            "reasons": reasons or [],
            "created": iso(utc_now()),
        }
        self.store.record(entry)
        self.agent.recorder.event(
            "watch", id=entry["id"], verdict=verdict, drifted=entry["drifted"], z=entry["z"],
            reasons=entry["reasons"], window=entry["window"],
        )
        self.last = {"id": entry["id"], "verdict": verdict, "at": entry["created"],
                     "drifted": entry["drifted"]}
        log.info("watch window %s: %s %s", entry["id"], verdict, "; ".join(entry["reasons"]))
        confirmed = self.confirmer.feed(verdict, window_of(entry) if verdict == DRIFT else None)
        if confirmed is not None:
            self._announce(confirmed, entry)

    def _announce(self, confirmed: Confirmed, latest: dict[str, Any]) -> None:
        agent = self.agent
        first = self.store.entry(confirmed.ids[0]) or latest
        drift = {
            "drifted": list(confirmed.drifted),
            "z": latest["z"],
            "estimate": latest.get("parameters") or {},
            "in_force": latest["in_force"],
            "since": first["created"],
            "watch": confirmed.ids,
            "mode": self.section.mode,
            "applied": None,
        }
        log.warning(
            "calibration drift confirmed by %d windows: %s", len(confirmed.ids),
            "; ".join(latest["reasons"]),
        )
        if self.section.mode == "auto":
            entry, reasons = self.history_entry(latest)
            if reasons:
                log.warning("drift not applied: %s", "; ".join(reasons))
                drift["reasons"] = reasons
            else:
                drift["applied"] = entry["id"]
        agent.recorder.event("drift", **{k: v for k, v in drift.items() if k != "estimate"})
        self.drift = {**drift, "at": iso(utc_now())}
        if agent.fleet is not None and hasattr(agent.fleet, "publish_drift"):
            try:
                agent.fleet.publish_drift(drift)
            except Exception:  # noqa: BLE001 - the fleet link never stops the agent
                log.exception("publishing the drift failed")
        if drift["applied"] is not None:
            agent.apply_entry(entry, TRIGGER)
            self.drift = {**drift, "at": iso(utc_now())}  # shown until the next verdicts

    def history_entry(self, watch: Mapping[str, Any]) -> tuple[dict[str, Any], list[str]]:
        """The history entry a judged window becomes when applied, and the gates' reasons
        to refuse it (empty: it may be applied)."""
        body = {
            k: v for k, v in watch.items()
            if k not in ("z", "z_joint", "verdict", "drifted", "reasons", "in_force", "error")
        }
        reasons = [] if watch.get("parameters") else ["the window has no estimate"]
        if not reasons:
            reasons = evaluate(body, self.agent.store.current, self.agent.settings.gates)
        entry = {
            **body,
            "job": watch["id"],
            "accepted": not reasons,
            "reasons": reasons,
            "trigger": TRIGGER,
            "logs": [],
            "watch": {"verdict": watch.get("verdict"), "z": watch.get("z"),
                      "drifted": watch.get("drifted")},
            "created": iso(utc_now()),
        }
        return entry, reasons

    def apply_window(self, window_id: str, busy: bool) -> TriggerReply | None:
        """A technician's ``apply`` of a watch window: None when no window has that id,
        else the reply (applied when it passes the gates and no calibration runs)."""
        window = self.store.entry(window_id)
        if window is None:
            return None
        entry, reasons = self.history_entry(window)
        if reasons:
            return TriggerReply(False, f"window {window_id}: {'; '.join(reasons)}")
        if busy:
            return TriggerReply(False, "a calibration is running; try again")
        self.agent.apply_entry(entry, "request")
        return TriggerReply(True, f"window {window_id} applied", window_id)

    def status(self) -> dict[str, Any]:
        """``status.watch``: mode, the last verdict and when, the confirmed drift if any."""
        running = self.worker.job.id if self.worker is not None else None
        return {"mode": self.section.mode, "last": self.last, "drift": self.drift,
                "running": running}
