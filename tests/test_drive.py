"""Drives made of legs: each leg does what it says, within the actuators' limits."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from drivers.sim import drive as dv

DT = 0.01


def _leg(c: dv.Commands, k: int) -> slice:
    start, end = c.leg_times[k]
    return slice(round(start / DT), round(end / DT))


def test_legs_travel_turn_and_stop_as_asked():
    drive = dv.Drive(
        (
            dv.Straight(3.0, 0.3),
            dv.Arc(1.5, -math.pi / 2, 0.3),
            dv.Stop(2.0),
            dv.reverse(1.0, 0.2),
            dv.Spiral(3.0, 1.0, 1.0, 1, 0.25),
        )
    )
    c = dv.commands(drive, DT)
    assert c.speed[0] == 0.0 and c.speed[-1] == 0.0
    assert np.abs(np.diff(c.speed)).max() <= drive.accel * DT + 1e-12
    assert np.abs(np.diff(c.curvature)).max() <= drive.max_curvature_rate * DT + 1e-12
    s = [_leg(c, k) for k in range(5)]
    assert np.sum(c.speed[s[0]]) * DT == pytest.approx(3.0, abs=0.01)
    turn = c.speed * c.curvature * DT
    assert np.sum(turn[s[1]]) == pytest.approx(-math.pi / 2, abs=0.01)
    still = np.flatnonzero(c.speed[s[2]] == 0.0)
    assert (len(still) - 1) * DT == pytest.approx(2.0, abs=0.02)
    assert c.speed[s[3]].min() == pytest.approx(-0.2)
    assert np.sum(c.speed[s[3]]) * DT == pytest.approx(-1.0, abs=0.01)
    spiral = slice(s[4].start + round(2 / DT), s[4].stop)  # steady after the first 2 s
    radius = 1.0 / c.curvature[spiral]
    assert radius[0] == pytest.approx(3.0, rel=0.05) and radius[-1] == pytest.approx(1.0, rel=0.05)
    assert np.all(np.diff(radius) <= 1e-9)  # shrinking all the way
    assert np.sum(np.abs(turn[s[4]])) == pytest.approx(2 * math.pi, abs=0.02)  # path angle


def test_calibration_manoeuvre_turns_in_one_way_and_out_the_other():
    for handedness, sign in ((dv.CW, -1), (dv.CCW, 1)):
        c = dv.commands(dv.calibration_manoeuvre(handedness=handedness), DT)
        first, second = (_leg(c, k) for k in (0, 1))
        turn = c.speed * c.curvature * DT
        assert sign * np.sum(turn[first]) == pytest.approx(2 * math.pi * 1.58, abs=0.02)
        assert -sign * np.sum(turn[second]) > 2 * math.pi * 1.5
        p = c.poses()
        assert np.ptp(p[:, 0]) < 8 and np.ptp(p[:, 1]) < 8  # stays within a room
    with pytest.raises(ValueError, match="handedness"):
        dv.calibration_manoeuvre(handedness="left")


def test_ordinary_routes_are_reproducible_and_vary():
    a, b = dv.ordinary_route(7), dv.ordinary_route(7)
    assert a == b and a != dv.ordinary_route(8)
    assert isinstance(a.legs[0], dv.Straight) and isinstance(a.legs[-1], dv.Straight)


def test_the_simulator_drives_a_drive_with_scans(tmp_path):
    from drivers.sim.simulate import SimConfig, simulate, write

    drive = dv.Drive((dv.Straight(1.0), dv.Arc(1.0, 1.0)))
    sim = simulate(SimConfig(seed=2, drive=drive))
    end = dv.commands(drive, 1 / 400).t[-1]
    assert abs((sim.joint_stamps[-1] - sim.joint_stamps[0]) * 1e-9 - end) < 0.1
    assert len(sim.scan_ranges) > 8 * (end - 1)
    heading = dv.commands(drive, 0.01).poses()[-1, 2]  # braking at the end still turns
    assert heading > 1.0 and sim.joint_poses[-1, 2] == pytest.approx(heading, abs=0.01)
    truth = json.loads(write(sim, tmp_path, "d")["truth"].read_text())
    assert [leg["leg"] for leg in truth["manoeuvre"]] == ["Straight", "Arc"]
