"""End to end with two lasers, each part its own process on 127.0.0.1: the virtual robot
serves a NAV350 per laser and the CAN bus on one clock; ``selfcal agent`` records both
lasers, detects the manoeuvre and calibrates the kinematics and both lasers' poses within
twice the engine's tolerances."""

from __future__ import annotations

import json
import queue
import time
from pathlib import Path

import pytest

from agent import rig
from agent.robotfile import load_robot
from drivers.sim.lasers import corner_pair
from drivers.sim.simulate import SimConfig, simulate, write
from drivers.sim.truth import errors, load_truth, tolerance

ROBOT = "twin"


def _wait(events: queue.Queue, kind: str, timeout: float):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            item = events.get(timeout=0.5)
        except queue.Empty:
            continue
        if item[0] == kind:
            return item[1]
    raise AssertionError(f"no {kind} event within {timeout} s")


@pytest.fixture()
def world(tmp_path: Path):
    sim = write(simulate(SimConfig(seed=2, drive=rig.demo_drive(), lasers=corner_pair())),
                tmp_path / "sim", ROBOT)
    fake, info = rig.start_fake_robot(sim["log"], sim["robot"], tmp_path, start_in_s=6.0)
    children = [fake]
    endpoint = f"tcp/127.0.0.1:{rig.free_port()}"
    state = tmp_path / "state"
    ports = info["nav350_ports"]
    robot = tmp_path / "agent.toml"
    robot.write_text(
        sim["robot"].read_text()
        + "".join(f'[nav350.{n}]\nhost = "127.0.0.1"\nport = {p}\n' for n, p in ports.items())
        + f'[can]\ninterface = "socketcand"\nhost = "127.0.0.1"\nport = {info["can_port"]}\n'
        + 'channel = "can0"\n'
        + f"[agent]\nstate_dir = {json.dumps(str(state))}\nsegment_s = 30.0\n"
        + f"[zenoh]\nlisten = [{json.dumps(endpoint)}]\n"
    )
    yield {"sim": sim, "info": info, "endpoint": endpoint, "state": state, "robot": robot,
           "dir": tmp_path, "children": children}
    for child in reversed(children):
        child.kill()


def test_the_agent_calibrates_two_lasers_from_the_manoeuvre(world) -> None:
    w = world
    agent = rig.start_agent(w["robot"], w["state"], w["dir"])
    w["children"].append(agent)
    watcher = rig.Watcher(ROBOT, w["endpoint"], timeout=30.0)
    try:
        # A generous bound: a busy machine calibrates later (the worker runs niced).
        entry = _wait(watcher.events, "calibration", w["info"]["end_at"] - time.time() + 300.0)
    finally:
        watcher.close()
    assert entry["trigger"] == "manoeuvre", entry
    spec = load_robot(w["sim"]["robot"])
    errs = errors(entry["parameters"], load_truth(w["sim"]["truth"]), list(spec.estimated))
    assert "rear.laser_yaw" in errs and "front.laser_x" in errs
    bad = {n: e for n, e in errs.items() if abs(e) > 2 * tolerance(n)}
    assert not bad, (bad, agent.tail())
