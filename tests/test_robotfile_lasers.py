"""[lasers.<name>]: several lasers in one robot file, their dotted keys and their errors."""

from __future__ import annotations

import math
import tomllib

import pytest

from agent.exports import degree_keys, laser_frames, static_frames
from agent.robotfile import RobotFileError, load_robot
from contract.params import hint, human_unit, is_angle, laser_pose, laser_view
from contract.watch import default_min_change
from tests.robots import TRICYCLE as ONE

TWO = """
[robot]
id = "twin"
model = "differential"
[joints]
left = "left_wheel"
right = "right_wheel"
[lasers.front]
topic = "/scan_front"
frame_id = "laser_front"
[lasers.rear]
topic = "/scan_rear"
[initial]
wheel_radius_left = 0.075
wheel_radius_right = 0.075
wheel_separation = 0.4
front.laser_x = 0.45
front.laser_y = 0.3
front.laser_yaw_deg = 45.0
rear.laser_x = -0.45
rear.laser_y = -0.3
rear.laser_yaw_deg = 178.0
rear.time_offset = 0.0
[bounds]
wheel_radius_left = 0.005
wheel_radius_right = 0.005
wheel_separation = 0.03
front = { laser_x = 0.02, laser_y = 0.02, laser_yaw_deg = 2.5 }
rear = { laser_x = 0.02, laser_y = 0.02, laser_yaw_deg = 5.0, time_offset = 0.05 }
"""  # [initial] spells a laser's keys dotted, [bounds] as an inline table: TOML's same keys


def load(tmp_path, text):
    path = tmp_path / "robot.toml"
    path.write_text(text)
    return load_robot(path)


def problems(tmp_path, text) -> list[str]:
    with pytest.raises(RobotFileError) as exc:
        load(tmp_path, text)
    return exc.value.errors


def test_two_lasers_have_dotted_keys_in_si(tmp_path):
    spec = load(tmp_path, TWO)
    assert list(spec.lasers) == ["front", "rear"]
    assert spec.lasers["front"].frame_id == "laser_front"
    assert spec.lasers["rear"].frame_id == "rear"  # default: the laser's name
    assert spec.initial["front.laser_yaw"] == pytest.approx(math.radians(45.0))
    assert spec.initial["front.time_offset"] == 0.0
    assert "laser_x" not in spec.initial
    # a box across the +-180 deg seam: 178 +- 5 deg
    assert spec.bounds["rear.laser_yaw"] == pytest.approx(math.radians(5.0))
    assert spec.estimated == (
        "wheel_radius_left", "wheel_radius_right", "wheel_separation",
        "front.laser_x", "front.laser_y", "front.laser_yaw",
        "rear.laser_x", "rear.laser_y", "rear.laser_yaw", "rear.time_offset",
    )
    assert spec.topics.scan is None and spec.topics.joints == "/joint_states"
    assert laser_pose(spec.initial, "rear") == pytest.approx((-0.45, -0.3, math.radians(178)))
    view = laser_view(spec.initial, "front")
    assert view["laser_x"] == 0.45 and "rear.laser_x" not in view and "wheel_separation" in view


def test_one_laser_file_means_what_it_meant(tmp_path):
    spec = load(tmp_path, ONE)
    assert spec.lasers == {} and spec.topics.scan == "/scan"
    assert "laser_x" in spec.initial and not any("." in n for n in spec.initial)


def test_laser_parameters_keep_their_units_and_hints():
    assert is_angle("rear.laser_yaw") and not is_angle("rear.laser_x")
    assert human_unit("front.time_offset") == (1e3, "ms")
    assert hint("rear.laser_x", "tricycle") == hint("laser_x", "tricycle")


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ('topic = "/scan_rear"', 'frame_id = "x"', "[lasers.rear] topic is required"),
        ('topic = "/scan_rear"', 'topic = "scan_rear"', "topic must be a topic name starting"),
        ('topic = "/scan_rear"', 'topic = "/scan_front"', "is laser 'front''s too"),
        ('topic = "/scan_rear"', 'topic = "/s"\nspeed = 1', "[lasers.rear] unknown key 'speed'"),
        ("[lasers.rear]", "[lasers.Rear]", "laser name 'Rear' must be lower case"),
        ("front.laser_x = 0.45\n", "", "[initial] front.laser_x is required"),
        ("rear.laser_x = -0.45", "side.laser_x = 1.0", "unknown laser 'side'"),
        ("front.laser_x = 0.45", "laser_x = 0.45", "[initial] unknown key 'laser_x'"),
        ("front.laser_y = 0.3", "front.laser_y = 'a'", "front.laser_y must be a number"),
        ("front = { laser_x = 0.02", "front = { laser_x = -0.02", "front.laser_x must be >= 0"),
        ("laser_yaw_deg = 5.0", "laser_yaw_deg = 95.0", "90 deg or more is no box"),
        ("laser_yaw_deg = 2.5 }", "laser_yaw_deg = 2.5, time_offset = 0.1 }",
         "front.time_offset is bounded but has no value"),
        ("[initial]", '[topics]\nscan = "/scan"\n[initial]', "[topics] scan: with [lasers]"),
    ],
)
def test_bad_laser_tables_name_what_is_wrong(tmp_path, old, new, message):
    assert old in TWO
    text = TWO.replace(old, new, 1)
    lines = problems(tmp_path, text)
    assert any(message in line for line in lines), lines


def test_empty_lasers_table_and_laser_keys_without_lasers(tmp_path):
    lines = problems(tmp_path, ONE + "\n[lasers]\n")
    assert any("[lasers] names no laser" in line for line in lines), lines
    text = ONE.replace("[bounds]", "front.laser_x = 0.4\n[bounds]")
    lines = problems(tmp_path, text)
    assert any("a laser's keys need its table [lasers.front]" in line for line in lines), lines


def test_gates_max_sigma_takes_laser_keys(tmp_path):
    spec = load(tmp_path, TWO + "[agent.gates.max_sigma]\nrear.laser_yaw_deg = 0.5\n")
    assert spec.agent.gates.max_sigma == {"rear.laser_yaw": pytest.approx(math.radians(0.5))}
    lines = problems(tmp_path, TWO + "[agent.gates.max_sigma]\nmid.laser_x = 0.5\n")
    assert any("unknown laser 'mid'" in line for line in lines), lines


def test_exports_name_a_frame_per_laser(tmp_path):
    spec = load(tmp_path, TWO)
    assert laser_frames(spec) == {"front": "laser_front", "rear": "rear"}
    frames = static_frames(spec, spec.initial)
    assert [f[3:] for f in frames] == [("base_link", "laser_front"), ("base_link", "rear")]
    assert frames[1][:3] == pytest.approx((-0.45, -0.3, math.radians(178.0)))
    one = load(tmp_path, ONE)
    assert [f[3:] for f in static_frames(one, one.initial)] == [("base_link", "laser")]
    assert "rear.laser_yaw" in (degree_keys(tomllib.loads(TWO)) or set())


def test_watch_defaults_apply_to_each_lasers_keys():
    assert default_min_change("rear.laser_yaw", True) == default_min_change("laser_yaw", True)
    assert default_min_change("front.laser_x") == default_min_change("laser_x") == 0.004
