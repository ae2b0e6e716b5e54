"""The delayed-ACK stall: a device with Nagle on that sends its sMA and sAN as two TCP
segments holds the sAN until the sMA is ACKed. With delayed ACKs (the kernel's default)
that is about 40 ms per answer; the driver re-arms TCP_QUICKACK after every receive, so
it is gone. Real sockets on loopback against the fake's ``nagle`` option; medians of ten
requests with bounds far apart (40 ms against well under one), not tight timing."""

from __future__ import annotations

import socket
import statistics
import time

import pytest

from drivers.nav350.client import Nav350Client
from drivers.nav350.config import Nav350Config
from drivers.nav350.fake import FakeNav350
from drivers.nav350.scanfeed import WorldFeed


def _round_trips(fake: FakeNav350, quickack: bool, n: int = 10) -> list[float]:
    """Seconds per mNEVAChangeState request (its sMA then its sAN), through the driver."""
    client = Nav350Client(Nav350Config(host="127.0.0.1", port=fake.port), quickack=quickack)
    link = client._connect()
    try:
        client._request(link, "sMN", "SetAccessMode", 3, 0xF4724744, timeout=5.0)
        out = []
        for _ in range(n):
            t = time.monotonic()
            client._request(link, "sMN", "mNEVAChangeState", 4, timeout=5.0)
            out.append(time.monotonic() - t)
        return out
    finally:
        link.close()


@pytest.fixture(scope="module")
def nagle_fake():
    with FakeNav350(WorldFeed(rate_hz=8.0, seed=0), nagle=True) as fake:
        yield fake


def test_linux_has_quickack():
    assert hasattr(socket, "TCP_QUICKACK")


def test_delayed_ack_stalls_a_two_segment_answer(nagle_fake):
    """Without QUICKACK the stall is there: the fake does reproduce the device."""
    assert statistics.median(_round_trips(nagle_fake, quickack=False)) > 0.025


def test_quickack_removes_the_stall(nagle_fake):
    stalled = statistics.median(_round_trips(nagle_fake, quickack=False))
    quick = statistics.median(_round_trips(nagle_fake, quickack=True))
    assert quick < 0.015 and quick < stalled / 3, (quick, stalled)


def test_polled_scans_arrive_without_the_stall(nagle_fake):
    """The driver's polling loop: no answer held 40 ms after the fake sent it."""
    client = Nav350Client(Nav350Config(host="127.0.0.1", port=nagle_fake.port))
    got = []
    for scan in client.scans():
        got.append((scan.sensor_ms, scan.host_ns))
        if len(got) >= 12:
            client.stop()
    sent = dict(nagle_fake.sent)
    late = [(host - sent[ms]) * 1e-9 for ms, host in got if ms in sent]
    assert len(late) >= 8
    assert statistics.median(late) < 0.015, late
