"""A calibration in its own low-priority process, so the drivers and recorder miss nothing.

The daemon writes a job file (JSON: robot file, log files, window, the parameters to start
from) and starts ``python -m agent.worker JOB.json`` at a lower priority. The worker reads
the window from the finished log files, runs ``calib.calibrate`` and writes the result
JSON next to the job (atomically), plus a small progress file the daemon shows in its
status. Its exit code is that of ``selfcal calibrate``: 0 done, 2 bad input, 3 data not
sufficient (the result, when there is one, is written all the same).
"""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from agent.outputs import atomic_write
from agent.states import WorkerExit

PROGRESS_EVERY_S = 0.5


@dataclass(frozen=True)
class Job:
    """One calibration to run: what data, which robot, where the outcome goes."""

    id: str
    robot_file: Path
    logs: tuple[Path, ...]
    start_ns: int
    end_ns: int
    initial: dict[str, float]
    trigger: str
    dir: Path

    @property
    def job_file(self) -> Path:
        return self.dir / f"{self.id}.job.json"

    @property
    def result_file(self) -> Path:
        return self.dir / f"{self.id}.result.json"

    @property
    def progress_file(self) -> Path:
        return self.dir / f"{self.id}.progress.json"

    @property
    def report_dir(self) -> Path:
        return self.dir / f"{self.id}.report"

    @property
    def output_file(self) -> Path:
        return self.dir / f"{self.id}.log"

    def to_json(self) -> dict[str, Any]:
        return {
            "id": self.id,
            "robot_file": str(self.robot_file),
            "logs": [str(p) for p in self.logs],
            "window": {"start_ns": self.start_ns, "end_ns": self.end_ns},
            "initial": self.initial,
            "trigger": self.trigger,
        }

    @classmethod
    def from_file(cls, path: Path) -> Job:
        data = json.loads(path.read_text(encoding="utf-8"))
        return cls(
            id=str(data["id"]),
            robot_file=Path(data["robot_file"]),
            logs=tuple(Path(p) for p in data["logs"]),
            start_ns=int(data["window"]["start_ns"]),
            end_ns=int(data["window"]["end_ns"]),
            initial={k: float(v) for k, v in data["initial"].items()},
            trigger=str(data.get("trigger", "request")),
            dir=path.parent,
        )


class WorkerProcess:
    """A running worker: poll it, read its progress, cancel it."""

    def __init__(self, job: Job, nice: int = 10, timeout_s: float = 600.0) -> None:
        self.job = job
        self.timeout_s = timeout_s
        self.started = time.monotonic()
        job.dir.mkdir(parents=True, exist_ok=True)
        atomic_write(job.job_file, json.dumps(job.to_json(), indent=2) + "\n")
        env = {k: v for k, v in os.environ.items() if k not in ("NOTIFY_SOCKET", "WATCHDOG_USEC")}
        env.setdefault("MPLCONFIGDIR", str(job.dir / "mpl"))
        self._out = open(job.output_file, "wb")  # noqa: SIM115 - closed in finish()
        # The worker lowers its own priority first thing: a preexec_fn would run Python in
        # a child forked from this multi-threaded process, which can deadlock.
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "agent.worker", str(job.job_file), "--nice", str(nice)],
            stdin=subprocess.DEVNULL,
            stdout=self._out,
            stderr=subprocess.STDOUT,
            env=env,
        )

    def poll(self) -> int | None:
        """The exit code once finished; a worker past its timeout is killed (code -9)."""
        code = self.proc.poll()
        if code is None and time.monotonic() - self.started > self.timeout_s:
            self.cancel()
            code = self.proc.poll()
        if code is not None:
            self._out.close()
        return code

    def progress(self) -> dict[str, Any] | None:
        try:
            return json.loads(self.job.progress_file.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None

    def result(self) -> dict[str, Any] | None:
        try:
            return json.loads(self.job.result_file.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None

    def output_tail(self, chars: int = 2000) -> str:
        try:
            return self.job.output_file.read_text(encoding="utf-8", errors="replace")[-chars:]
        except OSError:
            return ""

    def cancel(self) -> None:
        """Stop the worker: SIGTERM, then SIGKILL after 2 s."""
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(2.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._out.close()


# ------------------------------------------------------------------ the worker process


def run_job(job: Job) -> int:
    """Calibrate the job's window; write the result JSON; return the exit code."""
    from agent.robotfile import RobotFileError, load_robot
    from calib.calibrate import InsufficientData, calibrate, settings_from_table
    from contract.log import LogError, load_log

    last = [0.0]

    def progress(stage: str, done: int, total: int) -> None:
        now = time.monotonic()
        if now - last[0] >= PROGRESS_EVERY_S or done == total:
            last[0] = now
            payload = {"stage": stage, "done": done, "total": total}
            with contextlib.suppress(OSError):
                atomic_write(job.progress_file, json.dumps(payload))

    def write(payload: dict[str, Any]) -> None:
        atomic_write(job.result_file, json.dumps(payload, indent=2, allow_nan=False) + "\n")

    started = time.perf_counter()
    try:
        spec = load_robot(job.robot_file)
        spec = spec.with_initial(job.initial)
        settings = settings_from_table(spec.sections.get("calibration", {}))
        log = load_log(list(job.logs), spec).between(job.start_ns, job.end_ns)
    except (RobotFileError, LogError, OSError) as exc:
        write({"exit": WorkerExit.BAD_INPUT, "error": str(exc)})
        return WorkerExit.BAD_INPUT
    try:
        result = calibrate(log, spec, settings, progress)
    except InsufficientData as exc:
        payload = exc.result.to_json() if exc.result is not None else {}
        if exc.result is not None and job.trigger != "watch":
            payload["report"] = _plots(exc.result, job)
        write({**payload, "exit": WorkerExit.INSUFFICIENT, "error": str(exc)})
        return WorkerExit.INSUFFICIENT
    payload = result.to_json()
    payload["elapsed_s"] = time.perf_counter() - started
    if job.trigger != "watch":  # a watch window is judged, not looked at: no plots
        payload["report"] = _plots(result, job)
    write({**payload, "exit": WorkerExit.OK, "error": None})
    return WorkerExit.OK


def _plots(result: Any, job: Job) -> str | None:
    """Before/after plots for people (trajectories, residuals, cost); None if they fail."""
    from calib.report import write_plots

    try:
        job.report_dir.mkdir(parents=True, exist_ok=True)
        write_plots(result, job.report_dir)
    except Exception as exc:  # noqa: BLE001 - a plot never costs the calibration
        print(f"plots failed: {exc}", file=sys.stderr)
        return None
    return str(job.report_dir)


def main(argv: list[str] | None = None) -> int:
    """``python -m agent.worker JOB.json [--nice N]``."""
    argv = sys.argv[1:] if argv is None else argv
    nice = 0
    if len(argv) == 3 and argv[1] == "--nice" and argv[2].isdigit():
        nice, argv = int(argv[2]), argv[:1]
    if len(argv) != 1:
        print("usage: python -m agent.worker JOB.json [--nice N]", file=sys.stderr)
        return 2
    if nice > 0:
        os.nice(nice)  # below the drivers and the recorder
    return run_job(Job.from_file(Path(argv[0])))


if __name__ == "__main__":
    sys.exit(main())
