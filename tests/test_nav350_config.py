"""The [nav350] section: defaults, and errors that name the key."""

from __future__ import annotations

import re

import pytest

from agent.robotfile import RobotFileError, load_robot
from drivers.nav350.config import config_from_table
from drivers.nav350.source import Nav350Source, source_from_robot


def test_defaults_follow_the_framing():
    a = config_from_table({"host": "192.168.1.10"})
    assert (a.port, a.framing, a.access_level, a.password) == (2111, "cola-a", 3, 0xF4724744)
    assert a.frame_id == "laser" and a.reply_timeout == 5.0
    b = config_from_table({"host": "nav", "framing": "cola-b", "password": "b21ace26"})
    assert (b.port, b.password) == (2112, 0xB21ACE26)


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ({}, "host is required"),
        ({"host": "h", "prot": 2111}, "unknown key 'prot'"),
        ({"host": "h", "port": "2111"}, "port must be an integer, got '2111'"),
        ({"host": "h", "port": 70000}, "port must be in 1..65535, got 70000"),
        ({"host": "h", "port": True}, "port must be an integer, got True"),
        (
            {"host": "h", "framing": "cola-c"},
            "framing must be one of ['cola-a', 'cola-b'], got 'cola-c'",
        ),
        ({"host": "h", "framing": []}, "framing must be one of ['cola-a', 'cola-b'], got []"),
        (
            {"host": "h", "framing": {"a": 1}},
            "framing must be one of ['cola-a', 'cola-b'], got {'a': 1}",
        ),
        ({"host": "h", "password": 0xF4724744}, "password must be 8 hex digits in a string"),
        ({"host": "h", "reply_timeout": -1}, "reply_timeout must be in 0.01..120, got -1"),
        ({"host": "h", "frame_id": ""}, "frame_id must be a non-empty string, got ''"),
        ({"host": "h", "range_min": 5.0, "range_max": 1.0}, "range_max"),
    ],
)
def test_bad_tables_name_the_key(table, message):
    with pytest.raises(RobotFileError, match=re.escape(message)) as info:
        config_from_table(table)
    assert isinstance(info.value, RobotFileError)
    assert str(info.value).startswith("[nav350]")


def test_source_from_robot_reads_section_and_topics(sample_data, tmp_path):
    text = (sample_data / "sample_tricycle.robot.toml").read_text()
    text = text.replace('scan = "/scan"', 'scan = "/front_scan"\nlaser_pose = "/nav_pose"')
    text += '\n[nav350]\nhost = "10.0.0.5"\nframing = "cola-b"\nframe_id = "nav"\n'
    (tmp_path / "r.toml").write_text(text)
    src = source_from_robot(load_robot(tmp_path / "r.toml"))
    assert isinstance(src, Nav350Source)
    assert (src.config.host, src.config.port, src.config.frame_id) == ("10.0.0.5", 2112, "nav")
    assert (src.scan_topic, src.pose_topic) == ("/front_scan", "/nav_pose")


def test_robot_file_without_host_fails_clearly(sample_data, tmp_path):
    text = (sample_data / "sample_tricycle.robot.toml").read_text() + "\n[nav350]\nport = 2111\n"
    (tmp_path / "r.toml").write_text(text)
    with pytest.raises(RobotFileError, match="host is required"):
        source_from_robot(load_robot(tmp_path / "r.toml"))
