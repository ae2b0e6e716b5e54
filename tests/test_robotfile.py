"""Robot file parsing: units, defaults, and a clear error naming each bad key."""

from __future__ import annotations

import math
import re

import pytest

from agent.robotfile import RobotFileError, load_robot, parse_robot
from tests.robots import TRICYCLE as GOOD


def write(tmp_path, text):
    path = tmp_path / "robot.toml"
    path.write_text(text)
    return path


def test_good_file_in_si_and_radians(tmp_path):
    spec = load_robot(write(tmp_path, GOOD))
    assert spec.robot_id == "jarvis-01" and spec.model == "tricycle"
    assert spec.initial["steering_offset"] == pytest.approx(math.radians(-56.72))
    assert spec.bounds["laser_yaw"] == pytest.approx(math.radians(2.5))
    assert spec.initial["steering_scale"] == 1.0 and spec.bounds["steering_scale"] == 0.0
    assert spec.initial["time_offset"] == 0.0
    assert "time_offset" not in spec.estimated and "wheelbase" in spec.estimated
    assert spec.joint_names() == ("front_wheel", "steering")


def test_optional_parameters_estimated_when_initial_and_bounds_given(tmp_path):
    text = GOOD.replace("[bounds]", "time_offset = 0.0\nsteering_scale = 1.0\n[bounds]")
    text = text.replace("laser_yaw_deg = 2.5", "laser_yaw_deg = 2.5\ntime_offset = 0.05")
    spec = load_robot(write(tmp_path, text))
    assert "time_offset" in spec.estimated and "steering_scale" not in spec.estimated


def test_sample_robot_files_parse(sample_data):
    for path in sample_data.glob("*.robot.toml"):
        spec = load_robot(path)
        assert spec.estimated


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        (
            "wheel_diameter = 0.1522",
            "wheel_diameter = -0.15",
            "[initial] wheel_diameter must be > 0, got -0.15",
        ),
        ("wheel_diameter = 0.1522", "wheel_diamter = 0.15", "unknown key 'wheel_diamter'"),
        ('model = "tricycle"', 'model = "hovercraft"', "unknown model 'hovercraft'"),
        ('wheel = "front_wheel"', 'left = "front_wheel"', "unknown key 'left'"),
        ("laser_x = 0.194\n", 'laser_x = "far"\n', "laser_x must be a number"),
        ("laser_x = 0.02\n", "laser_x = -0.02\n", "laser_x must be >= 0"),
        ("wheelbase = 0.025", "wheelbase = 0.6", "wheelbase: the box"),
        ("wheelbase = 0.5891", "wheelbase_deg = 0.5891", "wheelbase is not an angle"),
        ("[topics]", "[topic]", "unknown section [topic]"),
        ('scan = "/scan"', 'scan = "scan"', "scan must be a topic name"),
        ('id = "jarvis-01"', "id = 3", "id must be a non-empty string"),
        ("laser_y = 0.0\n", "", "[initial] laser_y is required for model tricycle"),
        ("[topics]", '[agent]\nstate_dir = "~nosuchuser-selfcal/x"\n\n[topics]',
         "[agent] state_dir '~nosuchuser-selfcal/x': Could not determine home directory"),
        ("[topics]", '[zenoh]\nconfig = "~nosuchuser-selfcal/z.json5"\n\n[topics]',
         "[zenoh] config '~nosuchuser-selfcal/z.json5': Could not determine home directory"),
    ],
)
def test_bad_values_name_the_key(tmp_path, old, new, message):
    text = GOOD.replace(old, new, 1)
    assert text != GOOD
    with pytest.raises(RobotFileError, match=re.escape(message)):
        load_robot(write(tmp_path, text))


def test_bound_without_initial_is_an_error():
    import tomllib

    doc = tomllib.loads(GOOD)
    doc["bounds"]["time_offset"] = 0.05
    with pytest.raises(RobotFileError, match="time_offset is bounded but has no value"):
        parse_robot(doc)


@pytest.mark.parametrize("change, says", [
    (lambda d: d["initial"].update({1: 2}), "[initial] key 1 is not a string"),
    (lambda d: d.update({None: {"a": 1}}), "the document key None is not a string"),
    (lambda d: d["robot"].update(id="\udcff"), "[robot.id] holds '\\udcff', not text"),
])
def test_a_document_no_toml_file_gives_is_named_not_raised(change, says):
    """parse_robot's callers hand it dicts: what TOML cannot hold is a RobotFileError (found
    by a fuzz run: an AttributeError, a TypeError, an AssertionError)."""
    import tomllib

    doc = tomllib.loads(GOOD)
    change(doc)
    with pytest.raises(RobotFileError, match=re.escape(says)):
        parse_robot(doc)


def test_not_toml_and_missing_file(tmp_path):
    with pytest.raises(RobotFileError, match="not valid TOML"):
        load_robot(write(tmp_path, "[robot\nid="))
    with pytest.raises(RobotFileError, match="no such robot file"):
        load_robot(tmp_path / "nope.toml")


def test_driver_sections_are_kept_for_their_owners(tmp_path):
    spec = load_robot(write(tmp_path, GOOD + '[nav350]\nhost = "127.0.0.1"\n'))
    assert spec.sections["nav350"] == {"host": "127.0.0.1"}


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ({"segment_lenght": 0.5}, "unknown key 'segment_lenght'"),
        ({"segment_length": -1}, "[calibration] segment_length must be > 0, got -1"),
        ({"segment_length": "far"}, "[calibration] segment_length must be a number, got 'far'"),
        ({"pairing": "random"}, "pairing must be one of"),
        ({"deskew": "yes"}, "[calibration] deskew must be true or false, got 'yes'"),
        ({"cross_laser_matching": 0},
         "[calibration] cross_laser_matching must be true or false, got 0"),
    ],
)
def test_calibration_table_errors_name_the_key(table, message):
    from calib.calibrate import settings_from_table

    with pytest.raises(RobotFileError, match=re.escape(message)):
        settings_from_table(table)


def test_calibration_table_overrides_defaults():
    from calib.calibrate import settings_from_table

    s = settings_from_table({"segment_length": 1, "pairing": "mixed", "use_heading": False})
    assert s.segment_length == 1.0 and s.pairing == "mixed" and not s.use_heading
    assert s.cross_laser_matching  # the default: several lasers matched against each other
    assert not settings_from_table({"cross_laser_matching": False}).cross_laser_matching


def test_a_robot_file_can_turn_cross_laser_matching_off(tmp_path):
    from calib.calibrate import settings_from_spec

    spec = load_robot(write(tmp_path, GOOD + "[calibration]\ncross_laser_matching = false\n"))
    assert settings_from_spec(spec).cross_laser_matching is False
    assert settings_from_spec(load_robot(write(tmp_path, GOOD))).cross_laser_matching is True
