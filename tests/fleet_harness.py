"""Helpers for the fleet tests: a router process, the service process, HTTP on loopback."""

from __future__ import annotations

import contextlib
import json
import subprocess
import sys
import time
import urllib.error
import urllib.request
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from agent.rig import free_port
from tests.processes import read_line, stop
from tests.zenoh_harness import ROOT, env


@contextlib.contextmanager
def router(*args: str, port: int | None = None) -> Iterator[str]:
    """``selfcal router ARGS`` on a free loopback port; yield its endpoint once it listens."""
    port = port or free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    proc = subprocess.Popen([sys.executable, "-m", "agent.cli", "router", "--listen", endpoint,
                             *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env(), cwd=ROOT)
    try:
        line = read_line(proc)
        if "listening" not in line:
            raise RuntimeError(f"router did not start: {line} {proc.stderr.read()[-2000:]}")
        yield endpoint
    finally:
        stop(proc, grace=15.0)


def get(url: str, token: str | None = None, timeout: float = 10.0) -> tuple[int, Any]:
    """(HTTP status, decoded JSON or text) of a GET."""
    return request("GET", url, None, token, timeout)


def request(method: str, url: str, body: Any = None, token: str | None = None,
            timeout: float = 20.0) -> tuple[int, Any]:
    headers = {"content-type": "application/json"}
    if token:
        headers["authorization"] = f"Bearer {token}"
    data = None if body is None else (body if isinstance(body, bytes) else
                                      json.dumps(body).encode())
    req = urllib.request.Request(url, data=data, method=method, headers=headers)
    try:
        with urllib.request.urlopen(req, timeout=timeout) as r:
            raw, status, kind = r.read(), r.status, r.headers.get("content-type", "")
    except urllib.error.HTTPError as exc:
        raw, status, kind = exc.read(), exc.code, exc.headers.get("content-type", "")
    return status, json.loads(raw) if "json" in kind else raw.decode()


class Service:
    """A running ``selfcal fleet`` process and its base URL."""

    def __init__(self, proc: subprocess.Popen, url: str) -> None:
        self.proc, self.url = proc, url
        self.log: Path | None = None

    def api(self, path: str, **kw: Any) -> Any:
        status, body = get(self.url + path, **kw)
        assert status == 200, (path, status, body)
        return body

    def maybe(self, path: str) -> Any:
        """The JSON of a GET, or None when it is not 200 (a robot not heard of yet)."""
        status, body = get(self.url + path)
        return body if status == 200 else None

    def entries(self, robot: str) -> list[dict[str, Any]]:
        """The robot's calibration entries, none while the robot is unknown."""
        status, body = get(f"{self.url}/api/robots/{robot}/calibrations")
        return body["entries"] if status == 200 else []


@contextlib.contextmanager
def service(endpoint: str | None, db: str | Path, *args: str, http_port: int | None = None,
            log_dir: Path | None = None, timeout: float = 60.0) -> Iterator[Service]:
    """``selfcal fleet --connect endpoint --db db``; yield once its API answers; stop it.

    With ``endpoint`` None, ``args`` say how to join (``--listen ...``).

    Its stderr goes to ``log_dir`` (default: the SQLite file's directory)."""
    http_port = http_port or free_port()
    log_dir = log_dir or Path(db).parent
    err = open(log_dir / f"fleet-{http_port}.log", "w")  # noqa: SIM115
    proc = subprocess.Popen(
        [sys.executable, "-m", "agent.cli", "fleet",
         *(["--connect", endpoint] if endpoint else []), "--db", str(db),
         "--http", f"127.0.0.1:{http_port}", *args],
        stdout=subprocess.DEVNULL, stderr=err, text=True, env=env(), cwd=ROOT)
    svc = Service(proc, f"http://127.0.0.1:{http_port}")
    svc.log = Path(err.name)
    try:
        deadline = time.monotonic() + timeout
        while True:
            if proc.poll() is not None:
                raise RuntimeError(f"fleet service exited {proc.returncode}: "
                                   f"{svc.log.read_text()[-3000:]}")
            try:
                if get(svc.url + "/api/stats", timeout=2)[0] == 200:
                    break
            except OSError:
                pass
            if time.monotonic() > deadline:
                raise RuntimeError("fleet service did not answer")
            time.sleep(0.2)
        yield svc
    finally:
        stop(proc, grace=15.0)
        err.close()


def wait_for(what: str, fn: Callable[[], Any], timeout: float = 30.0, every: float = 0.3) -> Any:
    """Poll ``fn`` until it returns something truthy; its value, or AssertionError."""
    deadline, last = time.monotonic() + timeout, None
    while time.monotonic() < deadline:
        last = fn()
        if last:
            return last
        time.sleep(every)
    raise AssertionError(f"{what}: not within {timeout} s (last {last!r})")
