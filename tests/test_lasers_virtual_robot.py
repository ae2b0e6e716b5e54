"""The virtual robot with two lasers: `selfcal fake-robot` serves a NAV350 per laser and
the CAN bus on one clock (separate process, loopback), and `selfcal record` records all."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from agent import rig
from agent.cli import main
from contract.log import read_log
from tests import processes

ROOT = Path(__file__).resolve().parents[1]


def test_fake_robot_serves_each_laser_and_record_gets_them_all(tmp_path):
    assert main(["simulate", "--lasers", "corners", "--seed", "2", "--people", "0",
                 "--turns", "0.3", "--output-dir", str(tmp_path), "--name", "twin"]) == 0
    robot = tmp_path / "twin.robot.toml"
    ready = tmp_path / "ready.json"
    fake = subprocess.Popen(
        [sys.executable, "-m", "agent.cli", "fake-robot", "--log", str(tmp_path / "twin.mcap"),
         "--robot", str(robot), "--nav350-port", "0", "--can-port", "0", "--start-at",
         str(time.time() + 1.0), "--ready-file", str(ready)],
        cwd=ROOT, stdout=subprocess.PIPE, text=True,
    )
    try:
        assert fake.stdout is not None
        line = processes.read_line(fake)
        assert "front 127.0.0.1:" in line and "rear 127.0.0.1:" in line, line
        info = json.loads(ready.read_text())
        ports = info["nav350_ports"]
        recorder = tmp_path / "recorder.toml"
        assert set(ports) == {"front", "rear"}, ports
        recorder.write_text(robot.read_text() + rig.driver_tables(ports, info["can_port"]))
        out = tmp_path / "recorded.mcap"
        done = processes.record(recorder, out, 5)
        assert done.returncode == 0, done.stderr
    finally:
        processes.stop(fake)
    data = read_log(out, joint_names=("front_wheel", "steering"),
                    laser_topics={"front": "/scan_front", "rear": "/scan_rear"}, scan_topic=None)
    front, rear = data.lasers["front"], data.lasers["rear"]
    assert len(front.stamps_ns) >= 10 and len(rear.stamps_ns) >= 10  # 10 Hz each
    assert front.ranges.shape[1] == rear.ranges.shape[1] == 1081  # 270 deg at 0.25 deg
    assert front.frame_id == "laser_front" and rear.frame_id == "laser_rear"
    assert len(data.joints.stamps_ns) >= 50  # 25 Hz
    # one clock: the scans and the joints span the same seconds
    span = [(s.stamps_ns[0], s.stamps_ns[-1]) for s in (front, rear, data.joints)]
    assert np.ptp([a for a, _ in span]) < 1e9 and np.ptp([b for _, b in span]) < 1e9
