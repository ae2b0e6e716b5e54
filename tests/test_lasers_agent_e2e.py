"""End to end with two lasers, each part its own process on 127.0.0.1: the virtual robot
serves a NAV350 per laser and the CAN bus on one clock; ``selfcal agent`` records both
lasers, detects the manoeuvre and calibrates the kinematics and both lasers' poses within
twice the engine's tolerances."""

from __future__ import annotations

import time
from pathlib import Path

from agent import rig
from agent.robotfile import load_robot
from drivers.sim.lasers import corner_pair
from drivers.sim.simulate import SimConfig, simulate, write
from drivers.sim.truth import errors, load_truth, tolerance
from tests import processes

ROBOT = "twin"


def test_the_agent_calibrates_two_lasers_from_the_manoeuvre(tmp_path: Path) -> None:
    sim = write(simulate(SimConfig(seed=2, drive=rig.demo_drive(), lasers=corner_pair())),
                tmp_path / "sim", ROBOT)
    with processes.robot_world(sim, tmp_path) as w:
        watcher = rig.Watcher(ROBOT, w["endpoint"], timeout=30.0)
        try:
            # A generous bound: a busy machine calibrates later (the worker runs niced).
            entry, _ = watcher.wait("calibration", w["info"]["end_at"] - time.time() + 300.0)
        finally:
            watcher.close()
        agent_output = w["agent"].tail()
    assert entry["trigger"] == "manoeuvre", entry
    spec = load_robot(sim["robot"])
    errs = errors(entry["parameters"], load_truth(sim["truth"]), list(spec.estimated))
    assert "rear.laser_yaw" in errs and "front.laser_x" in errs
    bad = {n: e for n, e in errs.items() if abs(e) > 2 * tolerance(n)}
    assert not bad, (bad, agent_output)
