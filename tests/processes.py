"""The fakes as the robot runs them: each in its own process, on a loopback port."""

from __future__ import annotations

import contextlib
import os
import queue
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from agent import rig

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


def read_line(proc: subprocess.Popen[str], timeout: float = 60.0) -> str:
    """The next line ``proc`` prints on its stdout ("" at its end), waited for at most
    ``timeout`` s: a child that hangs before printing it is killed and named, where a bare
    ``readline`` would wait on it for ever."""
    assert proc.stdout is not None, "the process's stdout is not a pipe"
    stdout = proc.stdout
    line: queue.Queue[str] = queue.Queue()
    threading.Thread(target=lambda: line.put(stdout.readline()), daemon=True).start()
    try:
        return line.get(timeout=timeout)
    except queue.Empty:
        proc.kill()
        raise AssertionError(f"{proc.args} printed no line in {timeout:g} s") from None


@contextlib.contextmanager
def fake_can(*args: str) -> Iterator[tuple[subprocess.Popen[str], int]]:
    """``python -m agent.commands.fake_can ARGS --port 0`` in its own process: the process
    and the port it listens on; terminated on the way out if still running."""
    cmd = [sys.executable, "-m", "agent.commands.fake_can", *args, "--port", "0"]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    try:
        yield proc, int(read_line(proc).rsplit(":", 1)[1].split()[0])
    finally:
        stop(proc)
        proc.stdout.close()


@contextlib.contextmanager
def robot_world(
    sim: dict[str, Path], work: Path, start_in_s: float = 6.0
) -> Iterator[dict[str, Any]]:
    """The simulated drive ``sim`` played by ``selfcal fake-robot`` on loopback, and the
    agent's robot file for it (each laser's NAV350, the CAN bus, a state dir, a Zenoh
    endpoint to listen on), and ``selfcal agent`` on it: a dict of sim, info (the fake's
    ready file), endpoint, state, robot, dir, agent and children, the processes killed on
    the way out (append any started later)."""
    fake, info = rig.start_fake_robot(sim["log"], sim["robot"], work, start_in_s=start_in_s)
    children = [fake]
    try:
        endpoint = f"tcp/127.0.0.1:{rig.free_port()}"
        state = work / "state"
        robot = rig.agent_robot_file(
            sim["robot"], work / "agent.toml",
            nav350_port=info.get("nav350_ports", info["nav350_port"]),
            can_port=info["can_port"], state_dir=state, listen=endpoint,
        )
        agent = rig.start_agent(robot, state, work)
        children.append(agent)
        yield {"sim": sim, "info": info, "endpoint": endpoint, "state": state, "robot": robot,
               "dir": work, "agent": agent, "children": children}
    finally:
        for child in reversed(children):
            child.kill()


def record(robot: Path, out: Path, seconds: float) -> subprocess.CompletedProcess[str]:
    """``selfcal record --robot ROBOT --output OUT --seconds S`` in its own process."""
    return subprocess.run(
        [sys.executable, "-m", "agent.cli", "record", "--robot", str(robot), "--output",
         str(out), "--seconds", f"{seconds:g}"],
        cwd=ROOT, capture_output=True, text=True, timeout=120,
    )
