"""A whole simulated robot on one machine: the demo's and the end-to-end tests' set-up.

The simulator drives a route into a log; ``selfcal fake-robot`` plays it in real time as a
NAV350 (CoLa-A over loopback TCP) and a CAN bus (socketcand over loopback) on one clock;
``selfcal agent`` runs as its own process against them; a ``Watcher`` follows the robot
over Zenoh as a fleet client would. Every part is a separate process, every link a real
socket on 127.0.0.1.
"""

from __future__ import annotations

import json
import os
import queue
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import zenoh

from agent.api import robot_keys
from agent.zenoh_config import client_config
from drivers.sim import drive as legs
from drivers.sim.simulate import SimConfig, simulate, write

START_DELAY_S = 8.0  # s between launching the fake robot and the log starting to play
PRELUDE_LEGS = 3  # legs of ordinary driving before the manoeuvre in the demo drive


def demo_drive(handedness: str = "cw") -> Any:
    """About 15 s of ordinary driving (straights, a turn each way, a stop), then a compact
    calibration manoeuvre (2.0 -> 0.6 m, 1.15 turns each way at 0.35 m/s): about 75 s."""
    prelude = (
        legs.Straight(2.0, 0.4),
        legs.Arc(1.5, 1.0, 0.35),
        legs.Straight(1.5, 0.4),
        legs.Arc(1.5, -0.8, 0.3),
        legs.Stop(1.0),
    )
    manoeuvre = legs.calibration_legs(2.0, 0.6, 1.15, 0.35, handedness)
    return legs.Drive((*prelude, *manoeuvre, legs.Stop(2.0)))


def simulate_demo(out: Path, name: str = "demo", seed: int = 1) -> dict[str, Path]:
    """The demo drive of a tricycle (one person walking by) into ``out``: log, robot, truth."""
    return write(simulate(SimConfig(seed=seed, drive=demo_drive(), people=1)), out, name)


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def selfcal_command(*args: str) -> list[str]:
    """``selfcal ARGS`` as this interpreter runs it (no reliance on PATH)."""
    return [sys.executable, "-m", "agent.cli", *args]


@dataclass
class Child:
    """A child process with its output in a file; stopped with SIGTERM, then SIGKILL."""

    name: str
    proc: subprocess.Popen
    output: Path
    _file: IO[bytes]

    @classmethod
    def start(cls, name: str, argv: Sequence[str], output: Path, env: dict | None = None) -> Child:
        output.parent.mkdir(parents=True, exist_ok=True)
        f = open(output, "wb")  # noqa: SIM115 - closed in stop()
        environment = {**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})}
        proc = subprocess.Popen(
            list(argv), stdin=subprocess.DEVNULL, stdout=f, stderr=subprocess.STDOUT,
            env=environment,
        )
        return cls(name, proc, output, f)

    def alive(self) -> bool:
        return self.proc.poll() is None

    def tail(self, chars: int = 3000) -> str:
        self._file.flush()
        return self.output.read_text(encoding="utf-8", errors="replace")[-chars:]

    def stop(self, timeout: float = 20.0) -> int:
        """SIGTERM, wait, SIGKILL if needed; the exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._file.close()
        return int(self.proc.returncode)

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        self._file.close()


def start_fake_robot(
    log: Path, robot: Path, work: Path, start_in_s: float = START_DELAY_S
) -> tuple[Child, dict[str, Any]]:
    """``selfcal fake-robot`` on free ports; its ready-file info (ports, start and end)."""
    ready = work / "fake-robot.ready.json"
    ready.unlink(missing_ok=True)
    argv = selfcal_command(
        "fake-robot", "--log", str(log), "--robot", str(robot),
        "--nav350-port", "0", "--can-port", "0",
        "--start-at", f"{time.time() + start_in_s:.3f}", "--ready-file", str(ready),
    )
    child = Child.start("fake-robot", argv, work / "fake-robot.out")
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline:
        if ready.exists():
            return child, json.loads(ready.read_text(encoding="utf-8"))
        if not child.alive():
            raise RuntimeError(f"fake-robot exited: {child.tail()}")
        time.sleep(0.05)
    child.kill()
    raise RuntimeError("fake-robot did not get ready in 30 s")


def driver_tables(nav350_port: int | Mapping[str, int], can_port: int) -> str:
    """Robot-file tables for the virtual robot's drivers on loopback: one ``[nav350]`` (a port)
    or a ``[nav350.<laser>]`` per laser (a port by laser name), and ``[can]`` over socketcand."""
    ports = {"": nav350_port} if isinstance(nav350_port, int) else nav350_port
    text = "".join(
        f'[nav350{"." + name if name else ""}]\nhost = "127.0.0.1"\nport = {port}\n'
        for name, port in ports.items()
    )
    return text + (
        f'[can]\ninterface = "socketcand"\nhost = "127.0.0.1"\nport = {can_port}\n'
        'channel = "can0"\n'
    )


def agent_robot_file(
    sim_robot: Path,
    out: Path,
    *,
    nav350_port: int | Mapping[str, int],
    can_port: int,
    state_dir: Path,
    listen: str,
    extra: str = "",
) -> Path:
    """The simulated robot's file plus its drivers on loopback (``driver_tables``), the agent
    and Zenoh."""
    text = sim_robot.read_text(encoding="utf-8").rstrip() + "\n"
    text += driver_tables(nav350_port, can_port) + (
        f"[agent]\nstate_dir = {json.dumps(str(state_dir))}\nsegment_s = 30.0\n"
        f"[zenoh]\nlisten = [{json.dumps(listen)}]\n"
    )
    out.write_text(text + extra, encoding="utf-8")
    return out


def start_agent(robot: Path, state_dir: Path, work: Path) -> Child:
    """``selfcal agent`` as its own process (its journal-style output in work/agent.out)."""
    argv = selfcal_command("agent", "--robot", str(robot), "--state-dir", str(state_dir))
    return Child.start("agent", argv, work / "agent.out", env={"MPLCONFIGDIR": str(work / "mpl")})


class Watcher:
    """A fleet client: status and calibration of one robot, and its liveliness, as events."""

    def __init__(self, robot_id: str, endpoint: str, timeout: float = 10.0) -> None:
        self.keys = robot_keys(robot_id)
        self.events: queue.Queue[tuple[str, Any]] = queue.Queue()
        deadline = time.monotonic() + timeout
        while True:  # the agent may still be starting: a client fails at once until then
            try:
                self.session = zenoh.open(client_config([endpoint], timeout=1.0))
                break
            except zenoh.ZError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.2)
        self._subs = [
            self.session.declare_subscriber(self.keys.status, self._on("status")),
            self.session.declare_subscriber(self.keys.calibration, self._on("calibration")),
            self.session.liveliness().declare_subscriber(
                self.keys.alive, self._alive, history=True
            ),
        ]

    def _on(self, kind: str):
        def handle(sample: Any) -> None:
            try:
                self.events.put((kind, json.loads(bytes(sample.payload.to_bytes()))))
            except ValueError:
                self.events.put((kind, None))

        return handle

    def _alive(self, sample: Any) -> None:
        self.events.put(("alive", sample.kind == zenoh.SampleKind.PUT))

    def wait(
        self, kind: str, timeout: float, check: Callable[[Any], bool] = lambda body: True
    ) -> tuple[Any, list[tuple[str, Any]]]:
        """The body of the first event of ``kind`` passing ``check``, and every event seen
        until then, in order; TimeoutError naming what came when none does in ``timeout`` s."""
        seen: list[tuple[str, Any]] = []
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                item = self.events.get(timeout=0.5)
            except queue.Empty:
                continue
            seen.append(item)
            if item[0] == kind and check(item[1]):
                return item[1], seen
        raise TimeoutError(f"no {kind} event within {timeout} s; saw {[k for k, _ in seen]}")

    def query(self, key: str, payload: bytes | None = None, timeout: float = 5.0) -> Any:
        """The first answer's JSON body (ok or error), None when nothing answers."""
        for reply in self.session.get(key, payload=payload, timeout=timeout):
            sample = reply.ok if reply.ok is not None else reply.err
            if sample is None:  # zenoh gives every reply an ok or an err
                raise RuntimeError(f"zenoh reply to {key} carries neither a sample nor an error")
            try:
                return json.loads(bytes(sample.payload.to_bytes()))
            except ValueError:
                return None
        return None

    def close(self) -> None:
        for sub in self._subs:
            sub.undeclare()
        self.session.close()
