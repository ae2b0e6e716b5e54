"""Several NAV350s: ``[nav350.<laser>]`` tables checked at load, and `selfcal record`
recording two fake NAV350 processes (loopback) each on its laser's topic and frame."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from agent.recording import sources_for
from agent.robotfile import RobotFileError, load_robot
from contract.log import topic_messages
from tests import processes
from tests.test_robotfile_lasers import TWO

ROOT = Path(__file__).resolve().parents[1]
NAVS = """
[nav350.front]
host = "127.0.0.1"
port = {front}
[nav350.rear]
host = "127.0.0.1"
port = {rear}
frame_id = "rear_scanner"
"""


def _robot(tmp_path, front=2111, rear=2112, extra=""):
    path = tmp_path / "robot.toml"
    path.write_text(TWO + NAVS.format(front=front, rear=rear) + extra)
    return path


def test_each_laser_its_nav350_source(tmp_path):
    spec = load_robot(_robot(tmp_path))
    sources = sources_for(spec)
    assert [s.name for s in sources] == ["nav350.front", "nav350.rear"]
    assert [s.scan_topic for s in sources] == ["/scan_front", "/scan_rear"]
    assert [s.pose_topic for s in sources] == ["/scan_front_pose", "/scan_rear_pose"]
    assert sources[0].config.frame_id == "laser_front"  # the laser's, unless given
    assert sources[1].config.frame_id == "rear_scanner"
    assert sources[1].config.port == 2112


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        ('[nav350.side]\nhost = "127.0.0.1"\n', "unknown laser 'side' (in [nav350.side])"),
        ("", "[nav350.rear] port must be in 1..65535"),
    ],
)
def test_bad_nav350_tables_are_named(tmp_path, extra, message):
    path = _robot(tmp_path, rear=0 if not extra else 2112, extra=extra)
    with pytest.raises(RobotFileError) as exc:
        load_robot(path)
    assert any(message in line for line in exc.value.errors), exc.value.errors


def _fake(sample: Path) -> tuple[subprocess.Popen, int]:
    cmd = [sys.executable, "-m", "agent.cli", "fake-nav350", "--port", "0", "--log", str(sample)]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    line = processes.read_line(proc)
    assert "listening on 127.0.0.1:" in line, line
    return proc, int(line.split("127.0.0.1:")[1].split()[0])


def test_record_two_nav350s_each_on_its_topic(sample_data, tmp_path):
    sample = sample_data / "sample_tricycle.mcap"
    fakes = []
    try:
        front, front_port = _fake(sample)
        fakes.append(front)
        rear, rear_port = _fake(sample)
        fakes.append(rear)
        robot = _robot(tmp_path, front_port, rear_port)
        out = tmp_path / "two.mcap"
        done = processes.record(robot, out, 4)
        assert done.returncode == 0, done.stderr
    finally:
        for proc in fakes:
            processes.stop(proc)
    front_scans = list(topic_messages(out, "/scan_front"))
    rear_scans = list(topic_messages(out, "/scan_rear"))
    assert len(front_scans) >= 5 and len(rear_scans) >= 5  # 8 Hz each, after start-up
    assert {m.header.frame_id for m in front_scans} == {"laser_front"}
    assert {m.header.frame_id for m in rear_scans} == {"rear_scanner"}
    assert list(topic_messages(out, "/scan")) == []
