"""Each fault of the issue, injected by the fake over loopback: the driver recovers and
counts what it dropped; it never crashes, never busy-loops, and stops cleanly."""

from __future__ import annotations

import math
import socket
import threading
import time

import numpy as np
import pytest

from contract.arrays import PoseStream, Scans
from drivers.nav350.client import Nav350Client
from drivers.nav350.cola import make_framer
from drivers.nav350.config import Nav350Config
from drivers.nav350.fake import FakeNav350
from drivers.nav350.scanfeed import ReplayFeed
from drivers.nav350.telegrams import (
    MODE_STANDBY,
    build_values,
    parse,
    read_pose_data,
)
from tests.timing import GENEROUS_S, most_attempts, until

RATE = 40.0  # the fake runs faster than 8 Hz to keep the tests short
BEAMS = 720


@pytest.fixture(scope="module")
def source() -> ReplayFeed:
    rng = np.random.default_rng(7)
    n = 40
    ranges = np.round(rng.uniform(0.3, 20.0, (n, BEAMS)), 3).astype(np.float32)
    ranges[rng.random((n, BEAMS)) < 0.05] = np.inf
    stamps = np.arange(n, dtype=np.int64) * 50_000_000
    scans = Scans(stamps, -math.pi, 2 * math.pi / BEAMS, 0.05 / BEAMS, 0.05, 30.0, ranges)
    poses = np.column_stack((np.linspace(0, 2, n), np.zeros(n), np.linspace(-3, 3, n)))
    return ReplayFeed(scans, PoseStream(stamps, poses))


class Run:
    """A client polling the fake on a background thread, collecting its scans."""

    def __init__(self, fake: FakeNav350, **overrides) -> None:
        opts = dict(
            host="127.0.0.1",
            port=fake.port,
            framing=fake.framing,
            scan_rate=RATE,
            reply_timeout=0.5,
            startup_timeout=0.5,
            connect_timeout=0.3,
            backoff_initial=0.05,
            backoff_max=0.5,
        )
        opts.update(overrides)
        self.client = Nav350Client(Nav350Config(**opts))
        self.scans: list = []
        self._cond = threading.Condition()
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        for scan in self.client.scans():
            with self._cond:
                self.scans.append(scan)
                self._cond.notify_all()

    def wait_scans(self, n: int, timeout: float = GENEROUS_S) -> bool:
        with self._cond:
            return self._cond.wait_for(lambda: len(self.scans) >= n, timeout)

    def stop(self) -> dict[str, int]:
        self.client.stop()
        self._thread.join(3.0)
        assert not self._thread.is_alive(), "client thread did not stop"
        return self.client.stats()

    @property
    def stats(self) -> dict[str, int]:
        return self.client.stats()


@pytest.fixture
def fake(source):
    """CoLa-A: faults above the framing behave the same in both."""
    f = FakeNav350(source, rate_hz=RATE).start()
    yield f
    f.stop()


@pytest.fixture(params=["cola-a", "cola-b"])
def fake_ab(request, source):
    """Both framings, for faults in the byte stream."""
    f = FakeNav350(source, framing=request.param, rate_hz=RATE).start()
    yield f
    f.stop()


def run_with_fault(fake: FakeNav350, kind: str, count: int = 1, **params) -> dict[str, int]:
    """Poll 3 scans, inject, poll 3 more: the driver must come through."""
    run = Run(fake)
    try:
        assert run.wait_scans(3)
        fake.faults.add(kind, count, **params)
        assert run.wait_scans(len(run.scans) + 3 + count), run.stats
        assert fake.faults.applied[kind] == count
    finally:
        stats = run.stop()
    stamps = [s.stamp_ns for s in run.scans]
    assert all(b > a for a, b in zip(stamps, stamps[1:], strict=False))
    return stats


def test_dropped_connection_reconnects_and_redoes_start_up(fake):
    stats = run_with_fault(fake, "drop")
    assert stats["link_errors"] == 1 and stats["reconnects"] == 1 and stats["connects"] == 2
    assert fake.stats["connections"] == 2
    assert fake.stats["requests"] >= 2 * 7  # the start-up sequence went again


# (fault, its parameters, the client's counters after it), each a test of its own
COUNTED = {
    "answer_delayed_past_the_reply_timeout": (
        "delay", {"seconds": 0.8}, {"reply_timeouts": 1, "reconnects": 1}
    ),
    "sfa_is_counted_and_polling_goes_on": ("sfa", {"code": 5}, {"sfa_5": 1, "connects": 1}),
    "repeated_sfa_starts_over": (
        "sfa", {"count": 3, "code": 0xD}, {"sfa_D": 3, "startup_failures": 1, "reconnects": 1}
    ),
    "wrong_operating_mode_redoes_start_up": (
        "error", {"code": 1}, {"startup_failures": 1, "reconnects": 1}
    ),
}


@pytest.mark.parametrize(("kind", "params", "expected"), COUNTED.values(), ids=COUNTED)
def test_fault_is_counted_and_recovered(fake, kind, params, expected):
    stats = run_with_fault(fake, kind, **params)
    assert {k: stats.get(k) for k in expected} == expected


def test_error_code_4_still_yields_the_scan_without_pose(fake):
    run = Run(fake)
    try:
        assert run.wait_scans(3)
        fake.faults.add("error", 2, code=4)
        assert run.wait_scans(len(run.scans) + 5)
    finally:
        stats = run.stop()
    assert stats["no_pose"] == 2 and stats["connects"] == 1
    assert sum(s.pose is None for s in run.scans) == 2
    assert all(s.ranges.size == BEAMS for s in run.scans)


def test_other_error_codes_drop_the_answer(fake):
    stats = run_with_fault(fake, "error", code=7)
    assert stats["error_code_7"] == 1 and stats["connects"] == 1
    assert stats["scans"] == stats["answers"] - 1


def test_garbage_between_frames_is_counted_and_skipped(fake_ab):
    stats = run_with_fault(fake_ab, "garbage", count=3)
    assert stats["garbage_bytes"] == 600 and stats["connects"] == 1
    assert stats["scans"] == stats["answers"]


def test_frame_in_pieces_and_frames_in_one_read(fake_ab):
    stats = run_with_fault(fake_ab, "split", count=2, pieces=9, pause=0.005)
    stats2 = run_with_fault(fake_ab, "coalesce", count=2)
    for s in (stats, stats2):
        assert s["connects"] == 1 and s.get("parse_errors", 0) == 0
        assert s["scans"] == s["answers"]


def test_oversized_frame_is_dropped_and_counted(fake_ab):
    stats = run_with_fault(fake_ab, "oversize")
    assert stats["oversized_frames"] == 1 and stats["connects"] == 1


def test_corrupt_answer_is_a_parse_error_not_a_crash(fake_ab):
    stats = run_with_fault(fake_ab, "corrupt")
    assert stats["parse_errors"] == 1 and stats["connects"] == 1


def test_timestamp_going_backwards_is_dropped(fake):
    stats = run_with_fault(fake, "backwards", ms=300)
    assert stats["backwards_dropped"] == 1 and stats["scans"] == stats["answers"] - 1


def test_sensor_gone_and_back_reconnects_at_the_next_try(source):
    fake = FakeNav350(source, rate_hz=RATE).start()
    run = Run(fake, backoff_max=1.0)
    try:
        assert run.wait_scans(3)
        gone = time.monotonic()
        fake.stop()
        until(lambda: run.client.stats().get("connect_failures", 0) >= 2)  # refused meanwhile
        n = len(run.scans)
        fake.start()  # same port
        assert run.wait_scans(n + 1)
        down = time.monotonic() - gone
    finally:
        stats = run.stop()
        fake.stop()
    assert stats["connect_failures"] >= 2
    assert stats["connect_failures"] <= most_attempts(down, 0.05, 1.0)  # backing off
    assert stats["reconnects"] == 1


def test_connect_timeout_on_a_sensor_that_never_accepts():
    """A listener whose backlog is full: the SYN goes unanswered, connect times out."""
    lst = socket.socket()
    lst.bind(("127.0.0.1", 0))
    lst.listen(0)
    fillers = []
    for _ in range(3):
        s = socket.socket()
        s.setblocking(False)
        s.connect_ex(lst.getsockname())
        fillers.append(s)
    time.sleep(0.1)
    client = Nav350Client(
        Nav350Config(
            host="127.0.0.1",
            port=lst.getsockname()[1],
            connect_timeout=0.2,
            backoff_initial=0.05,
            backoff_max=0.2,
        )
    )
    got: list = []
    t0 = time.monotonic()
    t = threading.Thread(target=lambda: got.extend(client.scans()), daemon=True)
    t.start()
    until(lambda: client.stats().get("connect_failures", 0) >= 2)
    client.stop()
    elapsed = time.monotonic() - t0
    t.join(GENEROUS_S)
    for s in [*fillers, lst]:
        s.close()
    stats = client.stats()
    assert not t.is_alive() and not got
    # Each try waits out its 0.2 s connect timeout, then backs off.
    assert 2 <= stats["connect_failures"] <= most_attempts(elapsed, 0.05, 0.2, 0.2), stats


def test_wrong_password_backs_off_without_busy_loop(source):
    with FakeNav350(source, rate_hz=RATE) as fake:
        t0 = time.monotonic()
        run = Run(fake, password=0x12345678, backoff_max=0.2)
        until(lambda: run.client.stats().get("startup_failures", 0) >= 3)
        stats = run.stop()
        elapsed = time.monotonic() - t0
    assert not run.scans
    assert 3 <= stats["startup_failures"] <= most_attempts(elapsed, 0.05, 0.2)
    assert fake.stats["connections"] == stats["startup_failures"]


def test_device_answering_errors_instantly_is_not_hammered(fake):
    run = Run(fake)
    try:
        assert run.wait_scans(2)
        before = run.stats.get("error_code_7", 0)
        fake.faults.add("error", 20, code=7, instant=True)
        took = until(lambda: run.stats.get("error_code_7", 0) >= before + 20)
    finally:
        stats = run.stop()
    assert stats["error_code_7"] == 20 and stats["connects"] == 1
    # At most twice the scan rate: 20 instant answers take at least 20 half periods.
    assert took >= 0.9 * 20 * 0.5 / RATE


def test_clean_stop_leaves_the_device_in_standby(fake):
    run = Run(fake)
    assert run.wait_scans(2)
    assert fake.device.mode == 4
    run.stop()
    until(lambda: fake.device.mode == MODE_STANDBY)
    assert run.client.state == "stopped"
    until(lambda: not fake._conns)  # the connection was closed


def _exchange(sock: socket.socket, framer, payload: bytes, framing: str, answers: int):
    sock.sendall(framer.encode(payload))
    out: list[bytes] = []
    deadline = time.monotonic() + 2.0
    while len(out) < answers and time.monotonic() < deadline:
        out += framer.feed(sock.recv(65536))
    return [parse(p, framing) for p in out]


@pytest.mark.parametrize("framing", ["cola-a", "cola-b"])
def test_fake_refuses_polling_before_login_and_navigation(source, framing):
    with FakeNav350(source, framing=framing, rate_hz=RATE) as fake:
        sock = socket.create_connection(("127.0.0.1", fake.port), timeout=2.0)
        framer = make_framer(framing)
        poll = build_values(framing, "sMN", "mNPOSGetData", 1, 2)
        (t,) = _exchange(sock, framer, poll, framing, 1)
        assert t.kind == "sFA" and t.sfa_code == 1  # access denied
        (t,) = _exchange(sock, framer, build_values(framing, "sWN", "NEVACurrLayer", 0), framing, 1)
        assert t.kind == "sFA" and t.sfa_code == 0xA  # write access denied
        login = build_values(framing, "sMN", "SetAccessMode", 3, 0xF4724744)
        (t,) = _exchange(sock, framer, login, framing, 1)
        assert t.values() == (1,)
        ma, an = _exchange(sock, framer, poll, framing, 2)
        assert (ma.kind, an.kind) == ("sMA", "sAN")
        assert read_pose_data(an).error_code == 1  # wrong operating mode (standby)
        (t,) = _exchange(sock, framer, b"sMN mNPOSSetPose 0 0 0", framing, 1)
        assert t.sfa_code == 2  # unknown method
        sock.close()
