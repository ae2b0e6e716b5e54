"""Several lasers calibrated with the odometry: checked against the simulator's truth."""

from __future__ import annotations

import json
import math

import pytest

from agent.robotfile import load_robot
from calib.calibrate import calibrate
from calib.summary import summary
from contract.log import load_log
from drivers.sim.lasers import LaserMount, corner_pair, fov_scanner
from drivers.sim.truth import errors, tolerance, within_tolerance

# Module-scoped fixtures that calibrate or simulate: on one xdist worker, made once
pytestmark = pytest.mark.xdist_group("test_lasers_calibrate")


def _run(paths):
    spec = load_robot(paths["robot"])
    log = load_log(paths["log"], spec)
    truth = json.loads(paths["truth"].read_text())["true"]
    return spec, log, calibrate(log, spec), truth


@pytest.fixture(scope="module")
def corners(sim_logs):
    return _run(sim_logs(model="tricycle", seed=3, lasers=corner_pair(rear_time_offset=0.02),
                         estimate_time_offset=True))


@pytest.fixture(scope="module")
def blocked(sim_logs):
    return _run(sim_logs(model="differential", seed=4, lasers=corner_pair(rear_open_beams=12)))


def test_each_laser_its_scans_from_its_topic(corners):
    spec, log, _, _ = corners
    assert set(log.lasers) == {"front", "rear"} and log.scans is None
    assert log.lasers["front"].frame_id == "laser_front"
    fov = log.lasers["rear"].angle_increment * (log.lasers["rear"].ranges.shape[1] - 1)
    assert math.degrees(fov) == pytest.approx(270.0, abs=0.5)


def test_both_lasers_and_the_kinematics_within_tolerance(corners):
    spec, _, result, truth = corners
    assert result.observable, result.warnings
    errs = errors(result.parameters, truth, list(spec.estimated))
    assert "rear.time_offset" in errs and "front.laser_yaw" in errs
    assert all(within_tolerance(errs).values()), errs
    for name, err in errs.items():  # the reported sigma covers the error (4 sigma)
        assert abs(err) <= 4 * result.uncertainty[name] + 0.2 * tolerance(name), name
    # each laser its own clock: the rear one's 20 ms late, the front one's on time
    assert result.parameters["rear.time_offset"] == pytest.approx(0.02, abs=0.005)
    assert result.parameters["front.time_offset"] == pytest.approx(0.0, abs=0.005)


def test_result_json_names_each_lasers_parameters(corners):
    _, _, result, _ = corners
    out = json.loads(json.dumps(result.to_json()))
    assert "rear.laser_yaw" in out["parameters"] and "laser_yaw" not in out["parameters"]
    assert out["parameters"]["rear.laser_yaw"] == pytest.approx(math.radians(-135), abs=0.05)
    assert set(out["uncertainty"]) == set(out["initial"]) == set(out["parameters"])
    assert "front.laser_x" in out["covariance"]["estimated"]
    lasers = out["lasers"]
    assert set(lasers) == {"front", "rear"}
    assert lasers["front"]["pairs"] + lasers["rear"]["pairs"] == out["pairs"]
    assert out["rejected_pairs"] == sum(v["rejected_pairs"] for v in lasers.values())
    assert lasers["rear"]["topic"] == "/scan_rear" and lasers["rear"]["observable"]
    assert out["cross_laser_matching"]["used"] is True  # their views share two quadrants
    assert out["cross_laser_matching"]["pairs"] > 0
    text = summary(result)
    assert "laser front (/scan_front, frame laser_front):" in text
    assert "laser rear (/scan_rear, frame laser_rear):" in text
    assert text.index("wheelbase") < text.index("laser front") < text.index("front.laser_x")


def test_a_blocked_laser_is_unobservable_and_spoils_nothing(blocked):
    spec, _, result, truth = blocked
    rear = result.lasers["rear"]
    assert not rear["observable"] and not rear["used"]
    assert "too few points" in rear["reason"]
    assert rear["dropped_pairs"]["too_few_points"] > 0
    assert set(rear["unobservable"]) == {"rear.laser_x", "rear.laser_y", "rear.laser_yaw"}
    assert not result.observable and "rear.laser_yaw" in result.unobservable
    assert any("laser rear unobservable" in w for w in result.warnings)
    assert result.uncertainty["rear.laser_x"] is None
    assert result.parameters["rear.laser_x"] == spec.initial["rear.laser_x"]
    good = [n for n in spec.estimated if not n.startswith("rear.")]
    errs = errors(result.parameters, truth, good)
    assert all(within_tolerance(errs).values()), errs
    assert result.lasers["front"]["observable"]
    assert "UNOBSERVABLE" in summary(result) and "(unobservable)" in summary(result)
    cross = result.to_json()["cross_laser_matching"]  # nothing matched against a left-out one
    assert cross["used"] is False and "laser rear is left out" in cross["reason"]


@pytest.fixture(scope="module")
def seam(sim_logs):
    """A sideways laser (+90 deg, 180 deg of view) and a backward one whose box crosses the
    +-180 deg seam (nominal 179 deg +- 2.5 deg)."""
    mounts = (
        LaserMount("side", 0.0, 0.3, math.radians(90.0), scanner=fov_scanner(180.0, 721)),
        LaserMount("back", -0.4, 0.0, math.radians(179.0), phase=0.05),
    )
    return _run(sim_logs(model="differential", seed=6, lasers=mounts))


def test_sideways_and_backwards_lasers_across_the_seam(seam):
    spec, _, result, truth = seam
    assert spec.initial["back.laser_yaw"] + spec.bounds["back.laser_yaw"] > math.pi
    assert result.observable, result.warnings
    errs = errors(result.parameters, truth, list(spec.estimated))
    assert all(within_tolerance(errs).values()), errs
    # the sideways view (0-180 deg) and the backward one (44-314 deg) share 44-180 deg
    cross = result.to_json()["cross_laser_matching"]
    assert cross["used"] and cross["lasers"][0]["a"] == "side"
    yaw = cross["lasers"][0]["relative_pose"]["yaw"]  # back's in side's frame: 179 - 90
    assert yaw == pytest.approx(math.radians(89.0), abs=math.radians(5.0))
