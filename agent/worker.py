"""A calibration in its own low-priority process, so the drivers and recorder miss nothing.

The daemon writes a job file (JSON: robot file, log files, window, the parameters to start
from) and starts ``python -m agent.worker JOB.json`` at a lower priority. The worker reads
the window from the finished log files, runs ``calib.calibrate`` and writes the result
JSON next to the job (atomically), plus a small progress file the daemon shows in its
status. Its exit code is that of ``selfcal calibrate``: 0 done, 2 bad input, 3 data not
sufficient (the result, when there is one, is written all the same). The daemon's side
of a job (its file, the process it polls) is ``agent.jobs``.
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

from agent.jobs import Job
from agent.robotfile import RobotFileError, load_robot
from agent.states import Trigger, WorkerExit
from calib.calibrate import InsufficientData, calibrate, settings_from_table
from calib.report import write_plots
from contract.files import atomic_write
from contract.log import LogError, load_log

PROGRESS_EVERY_S = 0.5


# ------------------------------------------------------------------ the worker process


def run_job(job: Job) -> int:
    """Calibrate the job's window; write the result JSON; return the exit code."""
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
        if exc.result is not None and job.trigger != Trigger.WATCH:
            payload["report"] = _plots(exc.result, job)
        write({**payload, "exit": WorkerExit.INSUFFICIENT, "error": str(exc)})
        return WorkerExit.INSUFFICIENT
    payload = result.to_json()
    payload["elapsed_s"] = time.perf_counter() - started
    if job.trigger != Trigger.WATCH:  # a watch window is judged, not looked at: no plots
        payload["report"] = _plots(result, job)
    write({**payload, "exit": WorkerExit.OK, "error": None})
    return WorkerExit.OK


def _plots(result: Any, job: Job) -> str | None:
    """Before/after plots for people (trajectories, residuals, cost); None if they fail."""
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
