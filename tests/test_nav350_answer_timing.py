"""When the fake NAV350 answers a poll, and with which revolution: the last completed one.

A poll that finds a completed revolution the client has not had is answered at once (its
first beam then lies one period plus the poll's phase before the answer); otherwise the
answer waits for the sweep in progress to end. A revolution still sweeping is never
answered, and after a schedule's last revolution no answer comes.
"""

from __future__ import annotations

import math
import socket
import time

import numpy as np
import pytest

from contract.arrays import Scans
from drivers.nav350.cola import make_framer
from drivers.nav350.fake import FakeNav350, PeriodicSchedule
from drivers.nav350.scanfeed import ReplayFeed
from drivers.nav350.telegrams import build_values, parse, read_pose_data

PERIOD = 0.125
FRAMING = "cola-a"


@pytest.fixture(scope="module")
def source() -> ReplayFeed:
    n, beams = 8, 360
    ranges = np.full((n, beams), 5.0, dtype=np.float32)
    stamps = np.arange(n, dtype=np.int64) * 125_000_000
    return ReplayFeed(Scans(stamps, -math.pi, 2 * math.pi / beams, 1e-4, 0.05, 30.0, ranges))


class Session:
    """A raw CoLa-A client: logged in and in navigation mode."""

    def __init__(self, fake: FakeNav350) -> None:
        self.sock = socket.create_connection(("127.0.0.1", fake.port), timeout=3.0)
        self.framer = make_framer(FRAMING)
        self.pending: list[bytes] = []
        self.ask("sMN", "SetAccessMode", 3, 0xF4724744)
        self.ask("sMN", "mNEVAChangeState", 4, answers=2)

    def ask(self, kind: str, name: str, *values: int, answers: int = 1):
        self.sock.sendall(self.framer.encode(build_values(FRAMING, kind, name, *values)))
        out = []
        while len(out) < answers:
            while not self.pending:
                self.pending += self.framer.feed(self.sock.recv(1 << 16))
            out.append(parse(self.pending.pop(0), FRAMING))
        return out

    def poll(self) -> tuple[int, float]:
        """(timestampStart, monotonic time the answer arrived) of one wait=1 poll."""
        _, answer = self.ask("sMN", "mNPOSGetData", 1, 2, answers=2)
        arrived = time.monotonic()
        return read_pose_data(answer).channel("DIST1").timestamp_ms, arrived

    def close(self) -> None:
        self.sock.close()


def _sleep_until(t: float) -> None:
    time.sleep(max(0.0, t - time.monotonic()))


def _revolution(fake: FakeNav350, ms: int) -> int:
    """The revolution whose timestampStart is ``ms``."""
    return next(k for k in range(1000) if fake.scan_ms(k) == ms)


def test_poll_is_answered_with_the_last_completed_revolution(source):
    """Bounded by the times the poll went out and the answer came, not by a wall-clock
    window: a busy machine may send late or answer late, never break the rule."""
    with FakeNav350(source, framing=FRAMING, clock_start_ms=5000) as fake:
        s = Session(fake)
        try:
            # About 60 ms into revolution 4: revolution 3 is complete and new to this client.
            _sleep_until(fake.scan_start(4) + 0.06)
            sent = time.monotonic()
            ms, arrived = s.poll()
            k = _revolution(fake, ms)
            assert fake.answerable(sent) <= k <= fake.answerable(arrived)  # completed, the last
            # At once again: no revolution new to this client is complete yet (unless the
            # machine stalled), so the answer waits for the next one's sweep to end.
            sent = time.monotonic()
            ms, arrived = s.poll()
            k2 = _revolution(fake, ms)
            assert k2 > k  # never the same revolution twice
            assert k2 <= fake.answerable(arrived)  # never one still sweeping
            if fake.answerable(sent) == k:  # it had to wait: not before the sweep ended
                assert k2 == k + 1 and arrived >= fake.scan_start(k + 2)
        finally:
            s.close()


def test_no_answer_after_the_schedules_last_revolution(source):
    schedule = PeriodicSchedule(time.monotonic(), PERIOD, last=2)  # then it stops turning
    with FakeNav350(source, framing=FRAMING, schedule=schedule) as fake:
        s = Session(fake)
        try:
            _sleep_until(fake.scan_start(3) + 0.01)
            assert s.poll()[0] == fake.scan_ms(2)
            s.sock.settimeout(0.5)
            with pytest.raises(TimeoutError):
                s.poll()
        finally:
            s.close()
