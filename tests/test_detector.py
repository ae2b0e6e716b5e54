"""The manoeuvre detector on simulated joint states (no scans): it fires once on the
calibration manoeuvre, either way and on either robot, and on nothing else."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agent.detector import ManoeuvreDetector
from contract.sections import DetectorSection
from drivers.sim import drive as dv
from drivers.sim.simulate import SimConfig, simulate_joints

MODELS = ("tricycle", "differential")


def detect(drive: dv.Drive, model: str = "tricycle", seed: int = 1, **config):
    """Detections over the drive's joint states, the detector using the initial guess (the
    simulated robot is drawn away from it), plus the stamps and the detector."""
    j = simulate_joints(SimConfig(model=model, seed=seed, drive=drive, sim_rate_hz=100.0, **config))
    det = ManoeuvreDetector(model, j.initial)
    found = [d for s, q in zip(j.stamps, j.positions, strict=True) if (d := det.feed(int(s), q))]
    if (last := det.finish()) is not None:
        found.append(last)
    return found, j.stamps, det


def spiral_window(drive: dv.Drive, first_leg: int) -> tuple[float, float]:
    """Start and end (s from the first sample) of the spiral pair at legs first_leg, +1."""
    legs = dv.commands(drive, 0.01).leg_times
    return legs[first_leg][0], legs[first_leg + 1][1]


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("handedness", (dv.CW, dv.CCW))
def test_fires_once_on_the_calibration_manoeuvre(model, handedness):
    drive = dv.calibration_manoeuvre(handedness=handedness)
    found, stamps, _ = detect(drive, model)
    assert len(found) == 1
    d = found[0]
    start, end = spiral_window(drive, 0)
    assert d.handedness == handedness
    assert abs((d.start_ns - stamps[0]) * 1e-9 - start) < 2.0
    assert abs((d.end_ns - stamps[0]) * 1e-9 - end) < 2.0
    assert d.turn_in + d.turn_out > 2 * 2 * math.pi and 30 < d.travel < 45
    lo, hi = d.window_with_margin(5.0)
    assert (lo, hi) == (d.start_ns - 5_000_000_000, d.end_ns + 5_000_000_000)


@pytest.mark.parametrize(("model", "seed"), [("tricycle", 3), ("differential", 4)])
def test_fires_inside_ordinary_driving_with_the_right_window(model, seed):
    handedness = dv.CCW if seed % 2 else dv.CW
    manoeuvre = dv.calibration_manoeuvre(handedness=handedness)
    before = dv.ordinary_route(seed, legs=8)
    drive = before.then(manoeuvre, dv.ordinary_route(seed + 100, legs=8))
    found, stamps, _ = detect(drive, model, seed)
    assert len(found) == 1
    start, end = spiral_window(drive, len(before.legs))
    d = found[0]
    # The route's last straight may be faster than the detector's speed limit: the
    # manoeuvre starts once the robot has slowed down (0.2 m/s^2).
    assert -0.5 < (d.start_ns - stamps[0]) * 1e-9 - start < 3.0
    assert abs((d.end_ns - stamps[0]) * 1e-9 - end) < 2.0
    assert d.handedness == handedness


def test_fires_on_a_smaller_slower_manoeuvre_with_a_pause_and_coarse_sensors():
    inward, outward = dv.calibration_legs(2.0, 0.6, 1.3, 0.15)
    drive = dv.Drive((inward, dv.Stop(1.0), outward))
    coarse = {"ticks_per_rev": 1024, "steering_sigma_deg": 0.3, "steering_resolution_deg": 0.1}
    assert len(detect(drive, "tricycle", 2, **coarse)[0]) == 1
    assert len(detect(drive, "differential", 2, ticks_per_rev=1024)[0]) == 1


@pytest.mark.parametrize("model", MODELS)
def test_fires_once_on_the_manoeuvre_with_short_stops(model):
    drive = dv.model_manoeuvre(model, stops=2, pause=1.0)
    assert sum(isinstance(leg, dv.Stop) for leg in drive.legs) == 3
    found, stamps, _ = detect(drive, model)
    assert len(found) == 1
    legs = dv.commands(drive, 0.01).leg_times
    d = found[0]
    assert abs((d.start_ns - stamps[0]) * 1e-9 - legs[0][0]) < 2.0
    assert abs((d.end_ns - stamps[0]) * 1e-9 - legs[-1][1]) < 2.0


def test_fires_twice_on_two_manoeuvres():
    drive = dv.calibration_manoeuvre().then(dv.Straight(3.0), dv.calibration_manoeuvre())
    assert len(detect(drive)[0]) == 2


INWARD, OUTWARD = dv.calibration_legs()
NOT_THE_MANOEUVRE = {
    "straight": dv.straight_drive(40.0),
    "shunting": dv.shunting(2.0, 10),
    "circles one way": dv.circles(1.5, 1.0, direction=-1),
    "several circles": dv.circles(2.0, 4.0, direction=1),
    "figure-eight": dv.figure_eight(1.5, 2),
    "inward then stop": dv.Drive((INWARD, dv.Stop(3.0), dv.Straight(5.0))),
    "inward then straight": dv.Drive((INWARD, dv.Straight(5.0))),
    "inward, long stop, outward": dv.Drive((INWARD, dv.Stop(4.0), OUTWARD)),
    "inward, half outward": dv.Drive((INWARD, dv.Spiral(0.8, 3.0, 0.5, 1))),
    "half inward, outward": dv.Drive((dv.Spiral(3.0, 0.8, 0.5, -1), OUTWARD)),
    "inward, outward the same way": dv.Drive((INWARD, dv.Spiral(0.8, 3.0, 1.58, -1))),
    "steps of constant radius": dv.Drive(
        tuple(dv.Arc(r, s * 4 * math.pi) for r, s in ((3, -1), (0.8, -1), (0.8, 1), (3, 1)))
    ),
    "too fast": dv.calibration_manoeuvre(speed=0.8),
}


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("name", sorted(NOT_THE_MANOEUVRE))
def test_does_not_fire(name, model):
    assert detect(NOT_THE_MANOEUVRE[name], model)[0] == []


@pytest.mark.parametrize("seed", range(6))
def test_does_not_fire_on_ordinary_routes(seed):
    model = MODELS[seed % 2]
    assert (
        detect(dv.ordinary_route(seed, legs=24, max_speed=0.35 + 0.1 * seed), model, seed)[0] == []
    )


def test_progress_grows_through_the_manoeuvre():
    drive = dv.Straight(3.0), *dv.calibration_legs(handedness=dv.CCW)
    j = simulate_joints(SimConfig(seed=5, drive=dv.Drive(drive), sim_rate_hz=100.0))
    det = ManoeuvreDetector("tricycle", j.initial, DetectorSection())
    fractions, phases = [], []
    for s, q in zip(j.stamps, j.positions, strict=True):
        if det.feed(int(s), q) is not None:
            break
        p = det.progress
        fractions.append(p["fraction"])
        phases.append(p["phase"])
        assert p["handedness"] in (None, dv.CCW)
    else:
        pytest.fail("no detection")
    assert phases[0] == "idle" and phases[-1] == "spiral_out"
    assert "spiral_in" in phases
    f = np.array(fractions)
    assert f[0] == 0.0 and f[-1] > 0.95
    assert np.diff(f).min() > -0.02  # the start of the outward half may move a little
    assert det.progress["phase"] == "idle"  # fired and reset


def test_stricter_thresholds_refuse_the_reference_manoeuvre():
    drive = dv.calibration_manoeuvre()
    j = simulate_joints(SimConfig(seed=1, drive=drive, sim_rate_hz=100.0))
    for change in ({"min_turns": 2.0}, {"min_radius_ratio": 6.0}, {"max_speed": 0.2}):
        det = ManoeuvreDetector("tricycle", j.initial, DetectorSection(**change))
        found = [det.feed(int(s), q) for s, q in zip(j.stamps, j.positions, strict=True)]
        assert not any(found) and det.finish() is None, change
