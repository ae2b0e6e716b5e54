"""End to end, each part its own process, over real sockets on 127.0.0.1.

A virtual robot (``selfcal fake-robot``) plays a simulated drive in real time as a NAV350
(CoLa-A over TCP) and a CAN bus (socketcand over TCP) on one clock; ``selfcal agent`` runs
against them; this test follows it over Zenoh as a fleet client and drives it with
``selfcal trigger`` as a technician would. Ordinary driving, then one spiral pair: exactly
one calibration, triggered by the manoeuvre, accepted, within twice the engine's
tolerances. Then kill -9: the robot vanishes from Zenoh, and a restarted agent salvages the
log it was writing with at most about a second missing.
"""

from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from agent import rig
from agent.robotfile import load_robot
from contract.log import read_log, topic_messages
from drivers.sim.truth import TOLERANCE, errors, load_truth
from tests import processes

ROBOT = "e2e"


def _trigger(endpoint: str, *args: str, timeout: float = 30.0) -> subprocess.CompletedProcess:
    return subprocess.run(
        rig.selfcal_command("trigger", ROBOT, "--connect", endpoint, "--json", *args),
        capture_output=True, text=True, timeout=timeout,
    )


@pytest.fixture()
def robot_world(tmp_path: Path):
    sim = rig.simulate_demo(tmp_path / "sim", name=ROBOT, seed=2)
    with processes.robot_world(sim, tmp_path) as world:
        yield world


def test_the_robot_calibrates_itself_and_survives_kill_9(robot_world) -> None:
    w = robot_world
    agent = w["agent"]
    watcher = rig.Watcher(ROBOT, w["endpoint"], timeout=30.0)
    try:
        watcher.wait("alive", 60.0, lambda alive: alive)
        watcher.wait("status", 60.0, lambda s: s.get("state") == "recording")
        # Ordinary driving first: the detector must not fire on it.
        # A generous bound: a busy machine calibrates later (the worker runs niced).
        entry, seen = watcher.wait("calibration", w["info"]["end_at"] - time.time() + 300.0)
        states = [b.get("state") for k, b in seen if k == "status"]
        assert "manoeuvre" in states and "calibrating" in states
        assert entry["trigger"] == "manoeuvre", entry
        assert entry["accepted"], entry["reasons"]
        spec = load_robot(w["sim"]["robot"])
        errs = errors(entry["parameters"], load_truth(w["sim"]["truth"]), list(spec.estimated))
        bad = {n: e for n, e in errs.items() if abs(e) > 2 * TOLERANCE[n]}
        assert not bad, bad
        # The window is the manoeuvre's, not the ordinary driving before it (~15 s of it).
        start_s = entry["window"]["start_ns"] / 1e9 - w["info"]["start_at"]
        assert 5.0 < start_s < 25.0, start_s
        # Exactly one attempt, and it is in force.
        history = watcher.query(f"selfcal/{ROBOT}/calibration/history")
        assert [e["id"] for e in history["entries"]] == [entry["id"]]
        assert watcher.query(f"selfcal/{ROBOT}/calibration")["id"] == entry["id"]
        assert json.loads((w["state"] / "current.json").read_text())["id"] == entry["id"]

        # A technician's triggers, each a separate process.
        done = _trigger(w["endpoint"], "--apply", entry["id"], "--wait")
        assert done.returncode == 0, done.stdout + done.stderr
        armed = _trigger(w["endpoint"], "--arm")
        assert armed.returncode == 0 and '"accepted": true' in armed.stdout, armed.stdout
        assert _trigger(w["endpoint"], "--cancel").returncode == 0
        refused = _trigger(w["endpoint"], "--cancel")
        assert refused.returncode == 1 and "nothing to cancel" in refused.stdout
        unknown = _trigger(w["endpoint"], "--apply", "no-such-id")
        assert unknown.returncode == 1 and "no-such-id" in unknown.stdout

        # kill -9 while recording: the robot vanishes from the fleet's view at once.
        time.sleep(1.5)  # the parked robot keeps sending: data up to the kill
        killed_at = time.time_ns()
        agent.kill()
        watcher.wait("alive", 30.0, lambda alive: not alive)
    finally:
        watcher.close()
    logs = w["state"] / "logs"
    assert list(logs.glob("*.mcap.active")), "the crash left no file being written"

    # Restart: the unfinished file is salvaged before anything else; nothing else is lost.
    again = rig.start_agent(w["robot"], w["state"], w["dir"] / "restart")
    w["children"].append(again)
    deadline = time.monotonic() + 30.0
    while "ready" not in again.tail() and time.monotonic() < deadline:
        time.sleep(0.2)
    assert again.stop() == 0, again.tail()
    assert not list(logs.glob("*.mcap.active"))
    data = read_log(sorted(logs.glob("*.mcap")), joint_names=spec.joint_names())
    stamps = data.joints.stamps_ns[data.joints.stamps_ns < killed_at]
    assert (killed_at - stamps[-1]) / 1e9 < 1.2, (killed_at - stamps[-1]) / 1e9
    # From the drive's start to the kill no joint sample is missing (25 Hz, no gap).
    drive = stamps[stamps >= w["info"]["start_at"] * 1e9]
    assert drive.size > 25 * 60 and np.diff(drive).max() < 0.2e9, np.diff(drive).max() / 1e9
    events = [json.loads(m.data) for m in topic_messages(sorted(logs.glob("*.mcap"))[0],
                                                        "/selfcal/events")]
    assert {"state", "ready"} <= {e["kind"] for e in events}, events
