"""Helpers for the Zenoh tests: loopback ports, configs, the interface's stub process."""

from __future__ import annotations

import contextlib
import json
import os
import queue
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from tests.processes import stop

ROOT = Path(__file__).resolve().parents[1]
STUB = Path(__file__).with_name("zenoh_agent_stub.py")
LOCAL_ONLY = {"multicast": {"enabled": False}, "gossip": {"enabled": False}}


def peer_config(port: int, **extra: Any) -> dict[str, Any]:
    """A peer listening on tcp/127.0.0.1:port only, no scouting."""
    return {"mode": "peer", "listen": {"endpoints": [f"tcp/127.0.0.1:{port}"]},
            "connect": {"endpoints": []}, "scouting": LOCAL_ONLY, **extra}


def client_config(endpoint: str, timeout_ms: int = 2000, **extra: Any) -> dict[str, Any]:
    """A client connecting to one endpoint, no scouting."""
    return {"mode": "client", "connect": {"endpoints": [endpoint], "timeout_ms": timeout_ms},
            "listen": {"endpoints": []}, "scouting": LOCAL_ONLY, **extra}


def write_config(path: Path, config: dict[str, Any]) -> Path:
    path.write_text(json.dumps(config, indent=2))
    return path


def open_session(config: dict[str, Any]):
    import zenoh

    return zenoh.open(zenoh.Config.from_json5(json.dumps(config)))


def env() -> dict[str, str]:
    out = {k: v for k, v in os.environ.items() if k != "ZENOH_CONFIG"}
    out["PYTHONPATH"] = str(ROOT)
    return out


@contextlib.contextmanager
def stub(config_file: Path, robot: str = "r1", *args: str,
         timeout: float = 10.0) -> Iterator[subprocess.Popen]:
    """Run the interface's stub process; yield it once it printed ``ready``; always stop it."""
    proc = subprocess.Popen(
        [sys.executable, str(STUB), "--robot", robot, "--zenoh-config", str(config_file), *args],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env(), cwd=ROOT,
    )
    try:
        lines: queue.Queue[str] = queue.Queue()
        threading.Thread(target=lambda: [lines.put(x) for x in proc.stdout], daemon=True).start()
        deadline = time.monotonic() + timeout
        while True:
            try:
                if lines.get(timeout=max(0.01, deadline - time.monotonic())).strip() == "ready":
                    break
            except queue.Empty:
                proc.kill()
                raise RuntimeError(f"stub not ready: {proc.stderr.read()[-2000:]}") from None
        yield proc
    finally:
        stop(proc)


def selfcal(*args: str, timeout: float = 30.0, config: Path | None = None):
    """Run ``selfcal ARGS`` in a subprocess; return the CompletedProcess."""
    e = env()
    if config is not None:
        e["ZENOH_CONFIG"] = str(config)
    return subprocess.run([sys.executable, "-m", "agent.cli", *args], capture_output=True,
                          text=True, timeout=timeout, env=e, cwd=ROOT)


class Collector:
    """A thread-safe list of decoded JSON samples with a wait helper."""

    def __init__(self) -> None:
        self.items: list[Any] = []
        self.cond = threading.Condition()

    def __call__(self, sample: Any) -> None:
        with self.cond:
            self.items.append((str(sample.key_expr), str(sample.kind),
                               sample.payload.to_bytes()))
            self.cond.notify_all()

    def wait(self, pred, timeout: float = 5.0) -> Any:
        deadline = time.monotonic() + timeout
        with self.cond:
            while True:
                for item in self.items:
                    if pred(item):
                        return item
                left = deadline - time.monotonic()
                if left <= 0:
                    raise AssertionError(f"not seen within {timeout} s; got {self.items[-5:]}")
                self.cond.wait(left)


def get(session, selector: str, payload: bytes | None = None, timeout: float = 3.0):
    """``session.get`` replies as (ok, decoded-json-or-bytes) pairs."""
    out = []
    for reply in session.get(selector, payload=payload, timeout=timeout):
        sample = reply.ok if reply.ok is not None else reply.err
        raw = sample.payload.to_bytes()
        try:
            body = json.loads(raw)
        except ValueError:
            body = raw
        out.append((reply.ok is not None, body))
    return out
