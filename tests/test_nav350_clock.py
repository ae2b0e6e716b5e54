"""The sensor clock filter (offset and drift under one-sided delays, uint32 wrap, drops)
and the first-beam stamps of NAV350 answers under a simulated poll process."""

from __future__ import annotations

import numpy as np
import pytest

from drivers.nav350.clock import WRAP, FirstBeamStamper, SensorClock

HOST0 = 1_765_000_000_000_000_000


def simulate(clock: SensorClock, n: int, drift_ppm: float, start_ms: int, seed: int = 0):
    """Feed n scans at 8 Hz of sensor time; host = true time + exponential delay >= 1 ms."""
    rng = np.random.default_rng(seed)
    errors = []
    for k in range(n):
        sensor_s = k * 0.125
        true_host_ns = HOST0 + round(sensor_s / (1 + drift_ppm * 1e-6) * 1e9)
        delay_ns = round((0.001 + rng.exponential(0.004)) * 1e9)
        raw = (start_ms + k * 125) % WRAP
        assert clock.update(raw, true_host_ns + delay_ns)
        errors.append(clock.to_host_ns(raw) - true_host_ns)
    return np.asarray(errors) / 1e6  # ms


def test_offset_and_drift_are_recovered_across_the_wrap():
    clock = SensorClock()
    err = simulate(clock, 8 * 90, drift_ppm=300.0, start_ms=WRAP - 20_000)
    assert clock.unwrap(5) > WRAP  # the counter wrapped and time kept going forward
    assert clock.drift == pytest.approx(-300e-6, abs=40e-6)
    tail = err[-8 * 30 :]
    # Mapped time = true time + the smallest delay seen (about 1 ms), never jittering with it.
    assert np.all(tail > 0.0) and np.all(tail < 3.0), (tail.min(), tail.max())
    assert np.ptp(tail) < 1.5


def test_receive_time_alone_would_be_worse():
    clock = SensorClock()
    err = simulate(clock, 8 * 60, drift_ppm=0.0, start_ms=0, seed=3)
    rng = np.random.default_rng(3)
    naive = 1.0 + rng.exponential(4.0, 8 * 60)
    assert np.std(err[80:]) < 0.25 * np.std(naive)


def test_backwards_and_repeated_stamps_are_refused_and_counted():
    clock = SensorClock()
    assert clock.update(1000, HOST0)
    assert clock.update(1125, HOST0 + 125_000_000)
    assert not clock.update(1125, HOST0 + 250_000_000)  # repeated
    assert not clock.update(900, HOST0 + 260_000_000)  # went back
    assert clock.backwards == 2
    assert clock.update(1250, HOST0 + 375_000_000)


def test_wrap_is_not_taken_for_a_step_back():
    clock = SensorClock()
    assert clock.update(WRAP - 100, HOST0)
    assert clock.update(25, HOST0 + 125_000_000)
    assert clock.backwards == 0 and clock.resets == 0
    assert clock.to_host_ns(25) - clock.to_host_ns(WRAP - 100) == 125_000_000


def test_sensor_restart_starts_the_filter_over():
    clock = SensorClock(reset_after_s=5.0)
    for k in range(100):
        clock.update(600_000 + 125 * k, HOST0 + k * 125_000_000)
    assert clock.update(10, HOST0 + 100 * 125_000_000)  # rebooted: clock near zero
    assert clock.resets == 1
    assert clock.to_host_ns(10) == HOST0 + 100 * 125_000_000


# ---------------------------------------------------------------- first beams of answers

PERIOD = 0.125


def poll_process(
    stamper: FirstBeamStamper,
    seconds: float,
    *,
    seed: int,
    drift_ppm: float = 150.0,
    start_ms: int = WRAP - 20_000,
    first_poll_s: float | None = None,
    lazy: float = 0.2,
    processing_s: float = 0.002,
):
    """A NAV350 and a client polling it; (true first beam s, mapped stamp s) per scan.

    The device answers a poll with the last completed revolution at once when the client
    has not had it (the poll's phase: up to a period after the sweep ended), else when the
    next sweep ends, after ``processing_s``; transmission and the host add one-sided jitter
    with a heavy tail. The client polls again as soon as it has the answer, but one poll
    in ``1 / lazy`` comes up to 0.3 s late. The sensor clock drifts and wraps.
    """
    rng = np.random.default_rng(seed)
    rate = 1.0 + drift_ppm * 1e-6
    host0 = 1000.0

    def first_beam(k: int) -> float:
        return host0 + k * PERIOD / rate

    poll = host0 + (rng.uniform(0.0, 0.3) if first_poll_s is None else first_poll_s)
    last = -1
    out = []
    while poll < host0 + seconds:
        done = int(np.floor((poll - processing_s - host0) * rate / PERIOD)) - 1
        k = done if done > last else last + 1
        last = k
        answer = max(poll, first_beam(k + 1) + processing_s)
        late = rng.exponential(0.001) + (rng.random() < 0.05) * rng.exponential(0.02)
        receive = answer + 0.0003 + late
        sensor_ms = (start_ms + 125 * k) % WRAP
        for kk, stamp in stamper.add(k, sensor_ms, round(receive * 1e9)) or []:
            out.append((first_beam(kk) - host0, stamp / 1e9 - host0))
        think = 0.0005 + (rng.random() < lazy) * rng.uniform(0.0, 0.3)
        poll = max(receive + think, poll + PERIOD / 2)
    return np.asarray(out)


@pytest.mark.parametrize("seed", range(6))
def test_first_beam_stamps_within_5_ms_with_phase_jitter_drift_and_wrap(seed):
    stamper = FirstBeamStamper(PERIOD)
    got = poll_process(stamper, 90.0, seed=seed)
    err_ms = (got[:, 1] - got[:, 0]) * 1e3
    assert stamper.clock.unwrap(5) > WRAP  # the sensor clock wrapped during the run
    assert len(got) > 0.8 * 90 * 8  # nothing lost but the polls that came late
    assert np.all(np.diff(got[:, 1]) > 0)
    # Late by processing + the fastest transmission (about 2 ms), never early, never by
    # a poll's phase: every scan, the first ones of the session included.
    assert err_ms.min() > 0.0 and err_ms.max() < 5.0, (err_ms.min(), err_ms.max())


def test_first_answer_with_a_late_poll_is_held_until_the_clock_settles():
    """The session's first poll comes 100 ms after a sweep ended: answered at once, its
    receive time says nothing of when the sweep ended; it is held and stamped afterwards."""
    stamper = FirstBeamStamper(PERIOD)
    got = poll_process(stamper, 5.0, seed=1, first_poll_s=0.25 + 0.1, lazy=0.0)
    err_ms = (got[:, 1] - got[:, 0]) * 1e3
    assert got[0, 0] == pytest.approx(0.125, abs=1e-4)  # the revolution that had ended
    assert np.all(err_ms < 5.0) and np.all(err_ms > 0.0), err_ms[:4]


def test_receive_time_or_timestamp_start_as_the_answer_time_would_be_a_period_late():
    """What the stamper avoids: taking the receive time of an answer about a revolution
    as that revolution's first beam (or feeding the clock ``timestampStart`` as if the
    answer could leave at the first beam) stamps scans one period plus the phase late."""
    naive = SensorClock()
    stamper = FirstBeamStamper(PERIOD, clock=naive)
    stamper.period_ms = 0  # the clock fed timestampStart itself
    got = poll_process(stamper, 20.0, seed=2)
    lag_ms = (got[:, 1] - got[:, 0]) * 1e3
    assert np.median(lag_ms) > 120.0


def test_stamper_refuses_repeated_answers_and_drops_held_ones_at_reset():
    stamper = FirstBeamStamper(PERIOD)
    assert stamper.add("a", 1000, HOST0 + 125_000_000) == []  # held: not settled yet
    assert stamper.add("again", 1000, HOST0 + 130_000_000) is None  # same revolution
    assert stamper.reset() == 1
    assert not stamper.clock.started
    released = []
    for k in range(3):  # three answers agreeing on the envelope settle the clock
        released += stamper.add(k, 2000 + 125 * k, HOST0 + (k + 1) * 125_000_000 + 1_000_000)
    assert [item for item, _ in released] == [0, 1, 2]
    assert [s - HOST0 for _, s in released] == [1_000_000, 126_000_000, 251_000_000]
