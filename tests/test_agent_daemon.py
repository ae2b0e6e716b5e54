"""The daemon's logic on replayed drives: one calibration per manoeuvre, gates, requests.

The drivers are replaced by a source replaying a simulated log faster than real time; the
recorder, detector, worker process, gates and store are the real ones. The same chain over
real sockets and processes, in real time, is tests/test_agent_e2e.py.
"""

from __future__ import annotations

import json
import threading
import time
import tomllib
from dataclasses import replace
from pathlib import Path

import pytest

from agent.daemon import Agent
from agent.requests import TriggerRequest
from agent.robotfile import load_robot
from agent.settings import agent_settings
from contract.log import read_log
from drivers.sim import drive as legs
from drivers.sim.truth import TOLERANCE, errors, load_truth
from tests.agent_rig import ReplaySource, log_messages, rig_drive


def _run(robot: Path, log: Path, state: Path, *, until=None, timeout=240.0, spec=None):
    """Replay ``log`` into an agent until ``until(agent)`` (or the replay is done + 1 s)."""
    spec = spec or load_robot(robot)
    source = ReplaySource(log_messages(log, spec))
    agent = Agent(spec, robot, agent_settings(spec, state), [source])
    stop = threading.Event()
    thread = threading.Thread(target=agent.run, args=(stop,))
    thread.start()
    deadline = time.monotonic() + timeout
    done_at = None
    try:
        while time.monotonic() < deadline:
            if until is not None and until(agent):
                break
            if until is None and source.done:
                done_at = done_at or time.monotonic()
                if time.monotonic() - done_at > 1.0 and agent.worker is None and not agent.pending:
                    break
            time.sleep(0.05)
        else:
            pytest.fail(f"timed out in state {agent.state}")
    finally:
        stop.set()
        thread.join(30)
    return agent


@pytest.fixture(scope="module")
def manoeuvre_log(sim_logs):
    return sim_logs(drive=rig_drive(3, manoeuvre=True), people=1, seed=1)


@pytest.fixture(scope="module")
def ordinary_log(sim_logs):
    return sim_logs(drive=rig_drive(5, manoeuvre=False), seed=2)


def test_a_manoeuvre_gives_one_accepted_calibration(manoeuvre_log, tmp_path: Path) -> None:
    agent = _run(manoeuvre_log["robot"], manoeuvre_log["log"], tmp_path)
    history = agent.store.history()
    assert len(history) == 1, [h["reasons"] for h in history]
    entry = history[0]
    assert entry["trigger"] == "manoeuvre" and entry["accepted"], entry["reasons"]
    spec = load_robot(manoeuvre_log["robot"])
    errs = errors(entry["parameters"], load_truth(manoeuvre_log["truth"]), list(spec.estimated))
    bad = {n: e for n, e in errs.items() if abs(e) > 2 * TOLERANCE[n]}
    assert not bad, bad
    # In force: current.json, the robot-file TOML (fed back, it loads) and the ROS YAML.
    current = json.loads((tmp_path / "current.json").read_text())
    assert current["id"] == entry["id"]
    fed_back = tomllib.loads((tmp_path / "calibration.toml").read_text())["initial"]
    assert fed_back["wheel_diameter"] == pytest.approx(entry["parameters"]["wheel_diameter"])
    assert "ros__parameters:" in (tmp_path / "calibration.yaml").read_text()
    # The window and its files: finished MCAP segments that read back.
    assert entry["window"]["end_ns"] > entry["window"]["start_ns"]
    assert entry["logs"] and all(p.endswith(".mcap") for p in entry["logs"])
    data = read_log(entry["logs"], joint_names=spec.joint_names())
    assert data.joints.stamps_ns[0] <= entry["window"]["start_ns"] + 1e9
    # The next calibration starts from the one in force.
    assert agent.store.initial()["wheelbase"] == pytest.approx(entry["parameters"]["wheelbase"])


def test_ordinary_driving_gives_none(ordinary_log, tmp_path: Path) -> None:
    agent = _run(ordinary_log["robot"], ordinary_log["log"], tmp_path)
    assert agent.store.history() == []
    assert not (tmp_path / "current.json").exists()
    assert agent.recorder.stats()["counts"]["/scan"] > 100


def test_a_straight_window_is_rejected_and_nothing_applied(sim_logs, tmp_path: Path) -> None:
    paths = sim_logs(drive=legs.straight_drive(20.0, 0.4), seed=4)

    def until(agent: Agent) -> bool:
        if not hasattr(agent, "asked") and agent.ready and agent.sources[0].done:
            agent.asked = agent.submit(TriggerRequest("calibrate", seconds=3000.0))
        return bool(agent.store.history())

    agent = _run(paths["robot"], paths["log"], tmp_path, until=until)
    assert agent.asked.accepted and agent.asked.job
    entry = agent.store.history()[0]
    assert entry["job"] == agent.asked.job and entry["trigger"] == "request"
    assert not entry["accepted"] and entry["reasons"], entry
    assert not (tmp_path / "current.json").exists()


def test_a_wrong_initial_guess_at_the_edge_is_rejected(manoeuvre_log, tmp_path: Path) -> None:
    spec = load_robot(manoeuvre_log["robot"])
    truth = load_truth(manoeuvre_log["truth"])
    # The true wheelbase lies outside the box: the solution must end at its edge.
    initial = {**spec.initial, "wheelbase": truth["wheelbase"] + 1.5 * spec.bounds["wheelbase"]}
    spec = replace(spec, initial=initial)
    agent = _run(manoeuvre_log["robot"], manoeuvre_log["log"], tmp_path, spec=spec)
    entry = agent.store.history()[0]
    assert not entry["accepted"]
    assert any("wheelbase" in r and "edge" in r for r in entry["reasons"]), entry["reasons"]
    assert agent.store.current is None


def test_requests_arm_cancel_apply(manoeuvre_log, tmp_path: Path) -> None:
    replies = {}

    def until(agent: Agent) -> bool:
        if "arm" not in replies:
            replies["cancel_nothing"] = agent.submit(TriggerRequest("cancel"))
            replies["apply_unknown"] = agent.submit(TriggerRequest("apply", id="nope"))
            replies["arm"] = agent.submit(TriggerRequest("arm"))
            replies["arm_again"] = agent.submit(TriggerRequest("arm"))
        history = agent.store.history()
        if history and "apply" not in replies:
            replies["apply"] = agent.submit(TriggerRequest("apply", id=history[0]["id"]))
        return "apply" in replies

    agent = _run(manoeuvre_log["robot"], manoeuvre_log["log"], tmp_path, until=until)
    assert not replies["cancel_nothing"].accepted and "nothing" in replies["cancel_nothing"].reason
    assert not replies["apply_unknown"].accepted and "nope" in replies["apply_unknown"].reason
    assert replies["arm"].accepted and replies["arm"].job
    assert replies["arm_again"].job == replies["arm"].job
    entry = agent.store.history()[0]
    assert entry["id"] == replies["arm"].job and entry["trigger"] == "request"
    assert replies["apply"].accepted, replies["apply"].reason
    applied = json.loads((tmp_path / "current.json").read_text())["applied"]
    assert applied["by"] == "request"


def test_corrupt_state_is_reported_and_the_robot_file_used(manoeuvre_log, tmp_path: Path) -> None:
    (tmp_path / "current.json").write_text('{"id": "x", "parameters": ')

    def until(agent: Agent) -> bool:
        return agent.ready

    agent = _run(manoeuvre_log["robot"], manoeuvre_log["log"], tmp_path, until=until)
    assert "current.json" in (agent.last_error or "")
    assert agent.store.initial() == load_robot(manoeuvre_log["robot"]).initial
