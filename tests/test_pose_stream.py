"""Calibration from a laser pose stream (/laser_pose), robust to a few bad intervals."""

from __future__ import annotations

import numpy as np

from agent.robotfile import load_robot
from calib.calibrate import calibrate
from contract.log import read_log
from contract.se2 import compose
from drivers.sim.simulate import SimConfig, robot_toml, simulate, write_log
from drivers.sim.truth import TOLERANCE, errors


def pose_stream_log(tmp_path, bad_intervals: int):
    """The simulated drive with the laser's true poses (+1 mm noise) instead of scans."""
    sim = simulate(SimConfig(model="differential", seed=41, scanner=_tiny_scanner()))
    rng = np.random.default_rng(0)
    x = np.array([sim.true["laser_x"], sim.true["laser_y"], sim.true["laser_yaw"]])
    laser = compose(sim.scan_poses, np.broadcast_to(x, sim.scan_poses.shape))
    laser[:, :2] += rng.normal(0, 0.001, (len(laser), 2))
    bad = rng.choice(np.arange(50, len(laser) - 50), bad_intervals, replace=False)
    for k in bad:  # an interval wrong by centimetres: every later pose shifts
        laser[k:, :2] += rng.choice([-1, 1], 2) * 0.04
    path = tmp_path / "poses.mcap"
    write_log(sim, path, laser_poses=laser)
    robot = tmp_path / "robot.toml"
    robot.write_text(robot_toml(sim, "pose-stream", 'laser_pose = "/laser_pose"'))
    return path, robot, sim.true


def _tiny_scanner():
    from drivers.sim.scanner import ScannerModel

    return ScannerModel(beams=16)  # scans are not used: keep the simulation fast


def test_pose_stream_with_bad_intervals_calibrates(tmp_path):
    log_path, robot_path, truth = pose_stream_log(tmp_path, bad_intervals=4)
    spec = load_robot(robot_path)
    assert spec.topics.scan is None and spec.topics.laser_pose == "/laser_pose"
    log = read_log(
        log_path, joint_names=spec.joint_names(), scan_topic=None, pose_topic="/laser_pose"
    )
    result = calibrate(log, spec)
    errs = errors(result.parameters, truth, list(spec.estimated))
    assert all(abs(e) <= TOLERANCE[n] for n, e in errs.items()), errs
    assert result.rejected_pairs >= 4  # each bad interval spoils one pair, which is trimmed
