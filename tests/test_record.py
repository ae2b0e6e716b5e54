"""`selfcal record` over real loopback sockets: fake NAV350 + fake CAN -> one MCAP log."""

from __future__ import annotations

import threading

import can
import pytest

from agent.cli import main
from contract.log import read_log
from drivers.can.config import CanConfig, load_dbc
from drivers.can.fake import JointFrameEncoder, joint_arrays, publish
from drivers.can.socketcand import SocketcandServer
from drivers.nav350.fake import FakeNav350
from drivers.nav350.scanfeed import ReplayFeed
from tests.robots import TRICYCLE

ROBOT = TRICYCLE.replace('id = "jarvis-01"', 'id = "bench-robot"') + """
[nav350]
host = "127.0.0.1"
port = {nav_port}
[can]
interface = "socketcand"
host = "127.0.0.1"
port = {can_port}
channel = "can0"
"""


@pytest.fixture()
def robot_sensors(sample_data):
    """A fake NAV350 replaying the sample's scans and a socketcand bus with its joints."""
    sample = sample_data / "sample_tricycle.mcap"
    stop = threading.Event()
    with FakeNav350(ReplayFeed.from_log(sample)) as nav, SocketcandServer() as server:
        stamps, wheel, steering = joint_arrays(str(sample))
        config = CanConfig()
        encoder = JointFrameEncoder(config, load_dbc(config))

        def drive() -> None:
            bus = can.Bus(
                interface="socketcand", host="127.0.0.1", port=server.port, channel="can0"
            )
            try:
                publish(bus, encoder, stamps[:400], wheel[:400], steering[:400], stop=stop)
            finally:
                bus.shutdown()

        thread = threading.Thread(target=drive, daemon=True)
        thread.start()
        yield nav.port, server.port
        stop.set()
        thread.join(timeout=5)


def test_record_writes_scans_and_joints_in_the_contract(robot_sensors, tmp_path, capsys):
    nav_port, can_port = robot_sensors
    robot = tmp_path / "robot.toml"
    robot.write_text(ROBOT.format(nav_port=nav_port, can_port=can_port))
    out = tmp_path / "drive.mcap"
    assert main(["record", "--robot", str(robot), "--output", str(out), "--seconds", "3"]) == 0
    data = read_log(out, joint_names=("front_wheel", "steering"))
    assert len(data.scans.stamps_ns) >= 10  # 8 Hz for 3 s, after start-up
    assert data.scans.ranges.shape[1] == 1440
    assert len(data.joints.stamps_ns) >= 25  # 25 Hz
    assert "wrote" in capsys.readouterr().out


def test_record_without_drivers_is_bad_input(tmp_path, capsys):
    robot = tmp_path / "robot.toml"
    text = ROBOT.split("[nav350]")[0]
    robot.write_text(text)
    assert main(["record", "--robot", str(robot), "--output", str(tmp_path / "x.mcap")]) == 2
    assert "no driver" in capsys.readouterr().err
