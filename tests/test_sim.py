"""The simulator: fast ray casting equals the exhaustive one; the manoeuvre is a spiral."""

from __future__ import annotations

import numpy as np

from drivers.sim.manoeuvre import Spiral, commands
from drivers.sim.world import make_world, raycast, raycast_sweep


def test_sweep_raycast_equals_exhaustive_while_moving_and_turning():
    rng = np.random.default_rng(0)
    ring = np.linspace(0, 6, 100)
    segments = make_world(np.column_stack((3 * np.cos(ring), 3 * np.sin(ring))), rng)
    i = np.arange(1440)
    for _ in range(200):
        start = rng.uniform(-3, 3, 2)
        origins = start + np.outer(i / 1440, rng.normal(0, 0.05, 2))
        turn = rng.normal(0, 0.05)  # the robot turns while the scanner sweeps
        angles = rng.uniform(-np.pi, np.pi) + i * (2 * np.pi + turn) / 1440
        np.testing.assert_array_equal(
            raycast_sweep(origins, angles, segments, 30.0), raycast(origins, angles, segments, 30.0)
        )


def test_raycast_hits_a_wall_at_the_right_distance():
    wall = np.array([[2.0, -5.0, 2.0, 5.0]])
    r = raycast(np.zeros((3, 2)), np.array([0.0, np.pi / 4, np.pi]), wall, 30.0)
    np.testing.assert_allclose(r[:2], [2.0, 2.0 * np.sqrt(2)])
    assert np.isinf(r[2])


def test_manoeuvre_turns_clockwise_inwards_then_counter_clockwise_outwards():
    t, v, kappa = commands(Spiral(), 0.01)
    assert v[0] == 0.0 and v[-1] == 0.0 and v.max() == 0.25
    moving = v > 0.2
    k = kappa[moving]
    half = len(k) // 2
    assert (k[: half // 2] < 0).all() and (k[-half // 2 :] > 0).all()
    assert abs(k[: half // 2]).min() < abs(k[half - 50 : half]).max()  # radius shrinks
    assert 120 < t[-1] < 200  # a 2-3 minute drive


def test_a_given_truth_is_the_simulated_robot():
    from drivers.sim.simulate import REFERENCE, SimConfig, simulate

    given = dict(REFERENCE["differential"]["initial"], wheel_separation=0.41)
    sim = simulate(SimConfig(model="differential", seed=3, truth=given, spiral=Spiral(turns=0.2)))
    assert sim.true["wheel_separation"] == 0.41 and sim.true["time_offset"] == 0.0
