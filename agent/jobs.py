"""A calibration job as the daemon sees it: the job file it writes, and the low-priority
process (``python -m agent.worker JOB.json``, see ``agent.worker``) it polls, reads the
progress and result of, and cancels. Imports nothing of the engine: the daemon stays light.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from contract.files import atomic_write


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
        return json_object(self.job.progress_file)

    def result(self) -> dict[str, Any] | None:
        """The worker's result object; None where there is none or it is not a JSON object
        (a worker that died mid-write, a damaged disk)."""
        return json_object(self.job.result_file)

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


def json_object(path: Path) -> dict[str, Any] | None:
    """The JSON object in ``path``; None where it is missing, unreadable, not JSON or not an
    object (a worker that died mid-write, a damaged disk), never an error."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):
        return None
    return data if isinstance(data, dict) else None
