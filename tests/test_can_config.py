"""The [can] section: defaults of the reference robot, pass-through, errors naming the key."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest

from agent.robotfile import RobotFileError, load_robot
from drivers.can.config import (
    REFERENCE_DBC,
    CanConfig,
    load_dbc,
    parse_can_section,
)
from drivers.can.source import source_from_robot

ROBOT = """
[robot]
id = "t"
model = "tricycle"
[joints]
wheel = "front_wheel"
steering = "steering"
[initial]
wheel_diameter = 0.15
wheelbase = 0.59
steering_offset_deg = 0.0
laser_x = 0.2
laser_y = 0.0
laser_yaw_deg = 0.0
"""


def test_defaults_describe_the_reference_robot() -> None:
    c = parse_can_section({})
    assert c.bus == {"interface": "socketcan", "channel": "can0", "bitrate": 500_000}
    assert c.dbc == REFERENCE_DBC and c.dbc.is_file()
    assert c.wheel.counts_per_rev * c.wheel.gear_ratio == 163840
    assert c.wheel.rad_per_count == pytest.approx(2 * math.pi / 163840)
    assert c.steering.rad_per_unit == pytest.approx(math.pi / 180)
    db = load_dbc(c)
    wheel = db.get_message_by_name(c.wheel.message)
    steer = db.get_message_by_name(c.steering.message)
    assert (wheel.frame_id, wheel.length, wheel.is_extended_frame) == (0x181, 8, False)
    assert (steer.frame_id, steer.length, steer.is_extended_frame) == (0x182, 4, False)
    pos = wheel.get_signal_by_name("PositionActual")
    assert (pos.start, pos.length, pos.is_signed, pos.byte_order) == (0, 32, True, "little_endian")
    angle = steer.get_signal_by_name("SteeringAngle")
    assert (angle.length, angle.is_signed, angle.scale) == (16, True, 0.01)


def test_other_keys_go_to_python_can() -> None:
    c = parse_can_section(
        {
            "interface": "socketcand",
            "host": "127.0.0.1",
            "port": 29536,
            "tcp_tune": True,
            "wheel": {"counter_bits": 16},
            "steering": {"unit": "rad", "scale": -1.0},
        }
    )
    assert c.bus == {
        "interface": "socketcand",
        "channel": "can0",
        "bitrate": 500_000,
        "host": "127.0.0.1",
        "port": 29536,
        "tcp_tune": True,
    }
    assert c.wheel.counter_bits == 16 and c.steering.rad_per_unit == -1.0


@pytest.mark.parametrize(
    ("table", "names"),
    [
        ({"bitrate": "fast"}, "bitrate"),
        ({"policy": "both"}, "policy"),
        ({"max_age": -1}, "max_age"),
        ({"wheel": {"gear_ratio": 0}}, "gear_ratio"),
        ({"wheel": {"counts": 4096}}, "counts"),
        ({"wheel": {"counter_bits": 1}}, "counter_bits"),
        ({"steering": {"unit": "grad"}}, "unit"),
        ({"steering": "x"}, "can.steering"),
        ({"frames_topic": "frames"}, "frames_topic"),
        ({"filters": [1, 2]}, "filters"),
        ({"dbc": "~nosuchuser-selfcal/x.dbc"}, r"dbc '~nosuchuser-selfcal/x.dbc': Could not"),
    ],
)
def test_bad_values_name_the_key(table: dict, names: str) -> None:
    with pytest.raises(RobotFileError, match=names):
        parse_can_section(table)


def test_dbc_is_checked_against_the_signals(tmp_path: Path) -> None:
    with pytest.raises(RobotFileError, match="no such file"):
        load_dbc(parse_can_section({"dbc": "missing.dbc"}, tmp_path))
    bad = tmp_path / "bad.dbc"
    bad.write_text("this is not a DBC")
    with pytest.raises(RobotFileError, match="not a valid DBC"):
        load_dbc(parse_can_section({"dbc": "bad.dbc"}, tmp_path))
    with pytest.raises(RobotFileError, match=r"\[can.wheel\] message 'Nope'.*TractionTPDO1"):
        load_dbc(parse_can_section({"wheel": {"message": "Nope"}}))
    with pytest.raises(RobotFileError, match=r"\[can.steering\] status_signal 'X'"):
        load_dbc(parse_can_section({"steering": {"status_signal": "X"}}))
    with pytest.raises(RobotFileError, match="counter_bits 40 exceeds"):
        load_dbc(parse_can_section({"wheel": {"counter_bits": 40}}))


def test_source_from_robot_file(tmp_path: Path) -> None:
    path = tmp_path / "robot.toml"
    path.write_text(
        ROBOT + '[can]\ninterface = "virtual"\nchannel = "x"\n[can.wheel]\ngear_ratio = 10\n'
    )
    src = source_from_robot(load_robot(path))
    assert src.stream.names == ["front_wheel", "steering"]
    assert src.config.bus["interface"] == "virtual"
    assert src.config.wheel.gear_ratio == 10
    assert isinstance(src.config, CanConfig)


def test_source_needs_a_can_section(sample_data: Path) -> None:
    spec = load_robot(sample_data / "sample_differential.robot.toml")
    with pytest.raises(RobotFileError, match=re.escape("[can] section is required")):
        source_from_robot(spec)


@pytest.mark.parametrize("kind", [[], {"a": 1}, 3])
def test_a_general_joint_kind_that_is_no_name_is_a_clear_error(kind: object) -> None:
    with pytest.raises(RobotFileError, match=r"\[can.joints.left\] kind must be one of"):
        parse_can_section({"joints": {"left": {"kind": kind}, "right": {"kind": "counter"}}},
                          model="differential")
