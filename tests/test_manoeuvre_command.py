"""`selfcal manoeuvre`: a plan the controller can play, which the detector recognises."""

from __future__ import annotations

import json

import numpy as np
import pytest

from agent.cli import main
from agent.detector import ManoeuvreDetector
from drivers.sim.robot import drive


def _plan(tmp_path, robot, *options: str) -> tuple[int, dict | None]:
    out = tmp_path / "plan.json"
    rc = main(["manoeuvre", "--robot", str(robot), "--output", str(out), *options])
    return rc, json.loads(out.read_text()) if out.exists() else None


def _joints_of(plan: dict) -> tuple[np.ndarray, np.ndarray]:
    """Drive the plan's own speed and curvature with the robot of its parameters; joint
    samples at 25 Hz in the log contract."""
    p = plan["parameters"]
    t = np.array(plan["t"])
    speed, curvature = np.array(plan["speed"]), np.array(plan["curvature"])
    _, joints = drive(plan["model"], p, plan["dt"], speed, curvature)
    if plan["model"] == "tricycle":
        measured = (joints[:, 1] - p["steering_offset"]) / p["steering_scale"]
        np.testing.assert_allclose(plan["steering"], measured, atol=1e-5)
        joints = np.column_stack((joints[:, 0], measured))
    jt = np.arange(0.0, t[-1], 0.04)
    positions = np.column_stack([np.interp(jt, t, joints[:, k]) for k in range(2)])
    return np.round(jt * 1e9).astype(np.int64), positions


@pytest.mark.parametrize(
    ("robot", "options"),
    [
        ("sample_tricycle.robot.toml", ()),
        ("sample_differential.robot.toml", ("--handedness", "ccw", "--r-max", "2.5")),
    ],
)
def test_plan_is_recognised_by_the_detector(sample_data, tmp_path, robot, options):
    rc, plan = _plan(tmp_path, sample_data / robot, *options)
    assert rc == 0 and plan["schema"] == 1
    assert plan["robot"] == robot.removesuffix(".robot.toml")
    n = len(plan["t"])
    assert len(plan["speed"]) == len(plan["curvature"]) == n
    assert ("steering" in plan) == (plan["model"] == "tricycle")
    assert np.allclose(np.diff(plan["t"]), plan["dt"], atol=1e-6)
    assert max(plan["speed"]) == pytest.approx(0.25) and plan["speed"][-1] == 0.0
    assert abs(plan["duration"] - plan["t"][-1]) < 1e-6 and 30 < plan["travel"] < 45
    fp = plan["footprint"]
    x, y = np.array(fp["x"]), np.array(fp["y"])
    assert np.all(x >= fp["min"][0] - 1e-6) and np.all(y <= fp["max"][1] + 1e-6)
    r_max = plan["manoeuvre"]["r_max"]
    assert r_max < max(fp["size"]) < 3 * r_max
    assert plan["detector_check"]["fires"]

    stamps, positions = _joints_of(plan)
    det = ManoeuvreDetector(plan["model"], plan["parameters"])
    found = [d for s, q in zip(stamps, positions, strict=True) if (d := det.feed(int(s), q))]
    found += [d for d in (det.finish(),) if d]
    assert len(found) == 1
    assert found[0].handedness == plan["manoeuvre"]["handedness"]


def test_plan_with_stops_is_recognised_and_stops(sample_data, tmp_path):
    rc, plan = _plan(tmp_path, sample_data / "sample_tricycle.robot.toml", "--stops", "2")
    assert rc == 0 and plan["manoeuvre"]["stops"] == 2 and plan["manoeuvre"]["pause"] == 1.0
    assert plan["detector_check"]["fires"]
    speed = np.array(plan["speed"])
    rest = speed == 0.0
    # comes to rest twice in the inward half, once where it turns outwards, and at the end
    assert np.count_nonzero(rest[1:] & ~rest[:-1]) == 4
    stamps, positions = _joints_of(plan)
    det = ManoeuvreDetector(plan["model"], plan["parameters"])
    found = [d for s, q in zip(stamps, positions, strict=True) if (d := det.feed(int(s), q))]
    found += [d for d in (det.finish(),) if d]
    assert len(found) == 1


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (("--r-min", "3.0"), "--r-min (3.0) must be smaller than --r-max"),
        (("--speed", "-0.1"), "--speed must be a positive number"),
        (("--speed", "0.9"), "above the detector's limit"),
        (("--turns", "0.5"), "[agent.detector] min_turns"),
        (("--r-min", "2.0"), "[agent.detector] min_radius_ratio"),
        (("--r-max", "20"), "radii must lie within"),
        (("--dt", "nan"), "--dt must be a positive number"),
        (("--stops", "-1"), "--stops must be 0 to 10"),
        (("--stops", "2", "--pause", "1.8"), "[agent.detector] max_pause"),
        (("--stops", "2", "--pause", "0"), "--pause must be positive"),
    ],
)
def test_bad_options_exit_2(sample_data, tmp_path, capsys, options, message):
    rc, plan = _plan(tmp_path, sample_data / "sample_tricycle.robot.toml", *options)
    assert rc == 2 and plan is None
    assert message in capsys.readouterr().err


def test_bad_robot_file_exits_2(sample_data, tmp_path, capsys):
    assert _plan(tmp_path, tmp_path / "missing.toml")[0] == 2
    assert "no such robot file" in capsys.readouterr().err
    robot = tmp_path / "r.robot.toml"
    text = (sample_data / "sample_tricycle.robot.toml").read_text()
    robot.write_text(text + "[agent.detector]\nmin_turns = 0\n")
    assert _plan(tmp_path, robot)[0] == 2
    assert "[agent.detector] min_turns must be > 0" in capsys.readouterr().err
