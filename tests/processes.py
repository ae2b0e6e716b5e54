"""The fakes as the robot runs them: each in its own process, on a loopback port."""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def stop(proc: subprocess.Popen, grace: float = 5.0) -> None:
    """SIGTERM a process still running, then SIGKILL it if it has not exited in ``grace`` s."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(grace)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)


@contextlib.contextmanager
def fake_can(*args: str) -> Iterator[tuple[subprocess.Popen[str], int]]:
    """``python -m agent.commands.fake_can ARGS --port 0`` in its own process: the process
    and the port it listens on; terminated on the way out if still running."""
    cmd = [sys.executable, "-m", "agent.commands.fake_can", *args, "--port", "0"]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    try:
        yield proc, int(proc.stdout.readline().rsplit(":", 1)[1].split()[0])
    finally:
        if proc.poll() is None:
            proc.terminate()
            proc.wait(timeout=5)
        proc.stdout.close()
