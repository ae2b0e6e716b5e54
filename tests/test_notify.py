"""sd_notify client: a real AF_UNIX datagram socket stands in for systemd."""

from __future__ import annotations

import logging
import os
import socket
import struct
import subprocess
import sys
import tempfile
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest

from agent.notify import Notifier, Watchdog, watchdog_interval

ROOT = Path(__file__).resolve().parents[1]


class FakeSystemd:
    """A bound datagram socket receiving what the agent sends to $NOTIFY_SOCKET."""

    def __init__(self, address: str) -> None:
        self.address = address  # the $NOTIFY_SOCKET value
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_PASSCRED, 1)
        self.sock.bind(b"\0" + address[1:].encode() if address.startswith("@") else address)
        self.sock.settimeout(5.0)

    def receive(self) -> tuple[bytes, int]:
        """The next datagram and its sender's pid (SCM_CREDENTIALS, as systemd checks)."""
        size = struct.calcsize("3i")
        data, ancdata, _, _ = self.sock.recvmsg(4096, socket.CMSG_SPACE(size))
        pid = -1
        for level, kind, payload in ancdata:
            if level == socket.SOL_SOCKET and kind == socket.SCM_CREDENTIALS:
                pid = struct.unpack("3i", payload[:size])[0]
        return data, pid

    def messages(self) -> list[bytes]:
        """All datagrams waiting now."""
        out = []
        self.sock.setblocking(False)
        try:
            while True:
                out.append(self.sock.recv(4096))
        except BlockingIOError:
            return out
        finally:
            self.sock.settimeout(5.0)


@pytest.fixture(params=["path", "abstract"])
def systemd(
    request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch
) -> Iterator[FakeSystemd]:
    monkeypatch.delenv("WATCHDOG_USEC", raising=False)
    monkeypatch.delenv("WATCHDOG_PID", raising=False)
    with tempfile.TemporaryDirectory(prefix="sdn") as tmp:  # short: sun_path is 108 bytes
        if request.param == "path":
            address = str(Path(tmp) / "notify")
        else:
            address = f"@selfcal-test-{uuid.uuid4().hex}"
        fake = FakeSystemd(address)
        monkeypatch.setenv("NOTIFY_SOCKET", address)
        try:
            yield fake
        finally:
            fake.sock.close()


def test_messages_arrive_exactly(systemd: FakeSystemd) -> None:
    n = Notifier()
    assert n.enabled
    assert n.ready() and n.status("recording: 3 segments") and n.watchdog() and n.stopping()
    assert systemd.receive() == (b"READY=1", os.getpid())
    assert systemd.receive()[0] == b"STATUS=recording: 3 segments"
    assert systemd.receive()[0] == b"WATCHDOG=1"
    assert systemd.receive()[0] == b"STOPPING=1"
    assert systemd.messages() == []
    n.close()


def test_status_is_one_line(systemd: FakeSystemd) -> None:
    Notifier().status("calibrating\nsegment 4")
    assert systemd.messages() == [b"STATUS=calibrating segment 4"]


def test_unset_environment_hides_systemd_from_children(systemd: FakeSystemd) -> None:
    os.environ["WATCHDOG_USEC"] = "1000000"
    n = Notifier(unset_environment=True)
    assert "NOTIFY_SOCKET" not in os.environ and "WATCHDOG_USEC" not in os.environ
    assert n.ready()
    assert systemd.messages() == [b"READY=1"]


def test_no_op_without_notify_socket(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("NOTIFY_SOCKET", raising=False)
    n = Notifier()
    assert not n.enabled
    assert not n.ready() and not n.status("x") and not n.watchdog() and not n.stopping()
    assert not Watchdog(n, 1.0).maybe_ping(True)


@pytest.mark.parametrize("value", ["relative/path", "@", "vsock:2:1234"])
def test_unsupported_address_disables(
    value: str, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    monkeypatch.setenv("NOTIFY_SOCKET", value)
    with caplog.at_level(logging.WARNING, logger="agent.notify"):
        n = Notifier()
    assert not n.enabled and not n.ready()
    assert "unsupported NOTIFY_SOCKET" in caplog.text


def test_send_failure_never_raises_and_logs_once(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    monkeypatch.setenv("NOTIFY_SOCKET", str(tmp_path / "nobody-listens"))
    n = Notifier()
    with caplog.at_level(logging.DEBUG, logger="agent.notify"):
        assert not n.ready()
        assert not n.watchdog()
        assert not n.stopping()
    levels = [r.levelno for r in caplog.records]
    assert levels == [logging.WARNING, logging.DEBUG, logging.DEBUG]
    assert "sd_notify" in caplog.records[0].getMessage()


def test_watchdog_interval_from_environment() -> None:
    pid = str(os.getpid())
    assert watchdog_interval({"WATCHDOG_USEC": "30000000"}) == 15.0
    assert watchdog_interval({"WATCHDOG_USEC": "500000", "WATCHDOG_PID": pid}) == 0.25
    assert watchdog_interval({"WATCHDOG_USEC": "30000000", "WATCHDOG_PID": "1"}) is None
    assert watchdog_interval({"WATCHDOG_USEC": "0"}) is None
    assert watchdog_interval({"WATCHDOG_USEC": "soon"}) is None
    assert watchdog_interval({"WATCHDOG_USEC": "1000", "WATCHDOG_PID": "me"}) is None
    assert watchdog_interval({}) is None


def test_watchdog_reads_environment(systemd: FakeSystemd, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("WATCHDOG_USEC", "8000000")
    monkeypatch.setenv("WATCHDOG_PID", str(os.getpid()))
    assert Watchdog(Notifier()).interval == 4.0
    monkeypatch.setenv("WATCHDOG_PID", str(os.getpid() + 1))
    w = Watchdog(Notifier())
    assert not w.enabled and not w.maybe_ping(True)
    assert systemd.messages() == []


def test_watchdog_pings_at_interval_only_while_healthy(systemd: FakeSystemd) -> None:
    now = [100.0]
    w = Watchdog(Notifier(), 15.0, clock=lambda: now[0])
    assert w.enabled

    def step(t: float, healthy: bool) -> list[bytes]:
        now[0] = 100.0 + t
        w.maybe_ping(healthy)
        return systemd.messages()

    assert step(0.0, False) == []  # unhealthy from the start: nothing
    assert step(1.0, True) == [b"WATCHDOG=1"]  # first healthy turn pings at once
    assert w.seconds_until_due() == pytest.approx(15.0)
    assert step(8.0, True) == []
    assert step(15.9, True) == []
    assert w.seconds_until_due() == pytest.approx(0.1)
    assert step(16.0, True) == [b"WATCHDOG=1"]  # 15 s after the last ping
    assert step(31.5, False) == []  # due, but unhealthy: withheld
    assert step(45.0, False) == []
    assert w.seconds_until_due() == 0.0
    assert step(46.0, True) == [b"WATCHDOG=1"]  # healthy again: overdue, pings
    assert step(60.9, True) == []
    assert step(61.0, True) == [b"WATCHDOG=1"]


def test_watchdog_disabled_without_interval(systemd: FakeSystemd) -> None:
    w = Watchdog(Notifier(), None)
    assert not w.enabled and w.seconds_until_due() is None
    assert not w.maybe_ping(True)
    assert systemd.messages() == []


CHILD = """
import os
from agent.notify import Notifier, Watchdog
n = Notifier()
n.ready()
n.status(f"pid {os.getpid()}")
assert Watchdog(n).maybe_ping(True) == (os.environ.get("WATCHDOG_PID") is None)
n.stopping()
"""


@pytest.mark.parametrize("watchdog_pid", [None, "1"])
def test_protocol_across_processes(systemd: FakeSystemd, watchdog_pid: str | None) -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "WATCHDOG_USEC": "2000000"}
    if watchdog_pid:
        env["WATCHDOG_PID"] = watchdog_pid  # meant for another process: no pings
    proc = subprocess.run(
        [sys.executable, "-c", CHILD], env=env, capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 0, proc.stderr
    received = [systemd.receive() for _ in range(3 if watchdog_pid else 4)]
    pids = {pid for _, pid in received}
    assert len(pids) == 1 and pids != {os.getpid()}  # all from the child (NotifyAccess=main)
    child = pids.pop()
    expected = [b"READY=1", f"STATUS=pid {child}".encode()]
    expected += [] if watchdog_pid else [b"WATCHDOG=1"]
    assert [data for data, _ in received] == [*expected, b"STOPPING=1"]
    assert systemd.messages() == []
