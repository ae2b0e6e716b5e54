"""The sensor clock filter: offset and drift under one-sided delays, uint32 wrap, drops."""

from __future__ import annotations

import numpy as np
import pytest

from drivers.nav350.clock import WRAP, SensorClock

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
