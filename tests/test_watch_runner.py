"""The watch runner inside a real Agent (no drivers): verdicts become a confirmed drift,
``propose`` announces it, ``auto`` applies it through the gates (trigger ``drift``), a
technician applies a watch window by id, ``off`` does nothing, a new calibration resets."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from agent.daemon import Agent
from agent.requests import TriggerRequest
from agent.robotfile import load_robot, parse_robot
from agent.settings import agent_settings
from drivers.sim.simulate import reference_robot_toml


class Fleet:
    """What the agent would put on Zenoh, kept."""

    def __init__(self) -> None:
        self.drifts: list[dict] = []
        self.calibrations: list[dict] = []

    def publish_drift(self, body: dict) -> None:
        self.drifts.append(body)

    def publish_calibration(self, entry: dict) -> None:
        self.calibrations.append(entry)

    def publish_status(self, status: dict) -> None:
        pass

    def close(self) -> None:
        pass


def _agent(tmp_path: Path, mode: str, clock_ns=None) -> tuple[Agent, Fleet]:
    text = reference_robot_toml("tricycle", "r") + f'[agent.watch]\nmode = "{mode}"\n'
    robot = tmp_path / "robot.toml"
    robot.write_text(text)
    spec = load_robot(robot)
    fleet = Fleet()
    agent = Agent(spec, robot, agent_settings(spec, tmp_path / "state"), [],
                  fleet=lambda a: fleet, **({"clock_ns": clock_ns} if clock_ns else {}))
    return agent, fleet


def _result(agent: Agent, yaw_change: float) -> dict:
    params = dict(agent.store.initial())
    params["laser_yaw"] += yaw_change
    sigma = {n: 1e-4 for n in agent.spec.estimated}
    return {"parameters": params, "uncertainty": sigma, "observable": True, "unobservable": [],
            "at_edge": [], "pairs": 40, "rejected_pairs": 1,
            "cost": {"initial": 10.0, "final": 1.0}, "exit": 0, "error": None}


def _window(agent: Agent, yaw_change: float, k: int) -> None:
    s = 1_000_000_000
    agent.watch._judge((k * 60 * s, (k + 1) * 60 * s), _result(agent, yaw_change), f"w{k}",
                       agent.store.initial())


def test_propose_announces_a_confirmed_drift_and_applies_nothing(tmp_path: Path) -> None:
    agent, fleet = _agent(tmp_path, "propose")
    _window(agent, 0.0, 0)
    _window(agent, math.radians(1.5), 1)
    assert fleet.drifts == []  # one drift window is not confirmed
    _window(agent, math.radians(1.52), 2)
    assert len(fleet.drifts) == 1
    drift = fleet.drifts[0]
    assert drift["drifted"] == ["laser_yaw"] and drift["watch"] == ["w1", "w2"]
    assert drift["mode"] == "propose" and drift["applied"] is None
    assert drift["in_force"] == "robot_file" and drift["z"]["laser_yaw"] > 100
    assert agent.store.current is None
    assert agent.status()["watch"]["drift"]["drifted"] == ["laser_yaw"]
    stored = agent.watch.store.recent()
    assert [w["verdict"] for w in stored] == ["drift", "drift", "consistent"]
    assert {"id", "window", "in_force", "z", "verdict", "drifted", "reasons", "created"} <= set(
        stored[0])
    # A technician applies the latest window by its id: history trigger drift, in force.
    reply = agent._handle(TriggerRequest("apply", id="w2"))
    assert reply.accepted, reply.reason
    assert agent.store.current is not None and agent.store.current["id"] == "w2"
    assert agent.store.entry("w2")["trigger"] == "drift"
    assert agent.watch.drift is None and agent.watch.confirmer.streak == []  # reset


def test_auto_applies_through_the_gates_and_judges_against_it_next(tmp_path: Path) -> None:
    agent, fleet = _agent(tmp_path, "auto")
    _window(agent, math.radians(1.5), 0)
    _window(agent, math.radians(1.5), 1)
    assert fleet.drifts[0]["applied"] == "w1"
    assert agent.store.current["id"] == "w1" and agent.store.current["trigger"] == "drift"
    assert fleet.calibrations[-1]["id"] == "w1"
    _window(agent, 0.0, 2)  # the same laser pose again: consistent with the applied one
    last = agent.watch.store.recent(1)[0]
    assert last["verdict"] == "consistent" and last["in_force"] == "w1"


def test_auto_refuses_what_the_gates_refuse(tmp_path: Path) -> None:
    agent, fleet = _agent(tmp_path, "auto")
    for k in range(2):
        result = _result(agent, math.radians(1.5))
        result["at_edge"] = ["laser_yaw"]  # knocked beyond the search box
        agent.watch._judge((k, k + 1), result, f"w{k}", agent.store.initial())
    drift = fleet.drifts[0]
    assert drift["applied"] is None and "laser_yaw ended at the edge" in drift["reasons"][0]
    assert agent.store.current is None


def test_a_window_without_an_estimate_cannot_be_applied(tmp_path: Path) -> None:
    agent, _ = _agent(tmp_path, "propose")
    agent.watch._judged((0, 1), {}, "insufficient", reasons=["too little motion"], entry_id="w0")
    reply = agent._handle(TriggerRequest("apply", id="w0"))
    assert not reply.accepted and "no estimate" in reply.reason
    assert not agent._handle(TriggerRequest("apply", id="nope")).accepted


def test_off_runs_no_watch(tmp_path: Path) -> None:
    agent, _ = _agent(tmp_path, "off")
    agent.watch.planner.reset(-10**12)  # a window would be long due
    agent.watch.step()
    assert agent.watch.store.recent() == [] and agent.watch.worker is None


def test_a_calibration_first_drops_the_watch_window(tmp_path: Path) -> None:
    from agent.daemon import _Pending

    agent, _ = _agent(tmp_path, "propose")
    agent.watch.queued = (0, 1)
    agent.pending = _Pending("job", "request", 0, 1)
    agent.watch.step()
    assert agent.watch.queued is None and agent.watch.worker is None


def test_the_robot_file_section_is_in_the_settings(tmp_path: Path) -> None:
    spec = parse_robot(tomllib.loads(reference_robot_toml("tricycle", "r")
                                     + "[agent.watch]\nwindow_s = 30\n"))
    assert agent_settings(spec, tmp_path).watch.window_s == pytest.approx(30.0)


def test_the_watch_judges_with_both_full_covariances(tmp_path: Path) -> None:
    """The stored window carries ``z_joint``: its change under its own covariance plus the
    calibration in force's (not that one's sigma alone)."""
    import numpy as np

    from agent.watch.judge import joint_z

    agent, _ = _agent(tmp_path, "auto")
    names = list(agent.spec.estimated)

    def judged(yaw_change: float, k: int, variance: float) -> dict:
        r = _result(agent, yaw_change)
        r["covariance"] = {"estimated": names, "matrix": (np.eye(len(names)) * variance).tolist()}
        s = 1_000_000_000
        agent.watch._judge((k * 60 * s, (k + 1) * 60 * s), r, f"w{k}", agent.store.initial())
        return agent.watch.store.recent(1)[0]

    judged(math.radians(1.5), 0, 1e-8)
    judged(math.radians(1.5), 1, 4e-8)  # applied: in force, its covariance 4x its sigma^2
    assert agent.store.current["id"] == "w1"
    last = judged(4e-4, 2, 1e-8)  # from the one in force
    delta = np.array([4e-4 if n == "laser_yaw" else 0.0 for n in names])
    assert last["z"]["laser_yaw"] == pytest.approx(4e-4 / math.sqrt(2e-8), rel=1e-3)
    assert last["z_joint"] == pytest.approx(joint_z(delta, np.eye(len(names)) * 5e-8), rel=1e-6)
    assert last["z_joint"] != pytest.approx(joint_z(delta, np.eye(len(names)) * 2e-8), rel=1e-2)


def _circle(agent: Agent, from_s: float, to_s: float) -> None:
    """Joint samples at 25 Hz stamped from ``from_s`` to ``to_s``: 0.5 m/s on a 2 m circle."""
    initial = agent.store.initial()
    radius_wheel = initial["wheel_diameter"] / 2
    steer = math.atan(initial["wheelbase"] / 2.0) - initial["steering_offset"]
    for k in range(round(from_s * 25), round(to_s * 25) + 1):
        agent.watch.feed(k * 40_000_000, np.array([k * 0.04 * 0.5 / radius_wheel, steer]))


def test_a_window_whose_samples_come_late_is_judged_on_them(tmp_path: Path) -> None:
    """A busy computer delivers joint samples late, with their own stamps: the window due
    by the agent's clock waits for them instead of being judged on what has come so far."""
    now = [0]
    agent, _ = _agent(tmp_path, "propose", clock_ns=lambda: now[0])
    s = 1_000_000_000
    _circle(agent, 0.0, 12.0)  # 6 m, 0.48 turns: too little to calibrate on its own
    now[0] = 60 * s  # the window [0, 60 s] is due; most of its samples are on their way
    agent.watch.step()
    assert agent.watch.store.recent() == [] and agent.watch.queued is None
    assert list(agent.watch.due) == [(0, 60 * s)]
    now[0] = 62 * s
    _circle(agent, 12.04, 62.0)  # the rest arrives: enough motion, it is queued to calibrate
    agent.watch.step()
    assert agent.watch.store.recent() == [] and agent.watch.queued == (0, 60 * s)
    assert not agent.watch.due


def test_a_window_whose_samples_never_come_is_judged_on_what_came(tmp_path: Path) -> None:
    from agent.watch.runner import LATE_S

    now = [0]
    agent, _ = _agent(tmp_path, "propose", clock_ns=lambda: now[0])
    s = 1_000_000_000
    _circle(agent, 0.0, 12.0)
    now[0] = 60 * s
    agent.watch.step()
    assert agent.watch.store.recent() == []
    now[0] = round((60 + LATE_S) * s)  # the joints went silent: judged with what came
    agent.watch.step()
    verdicts = agent.watch.store.recent()
    assert [w["verdict"] for w in verdicts] == ["insufficient"], verdicts
    assert verdicts[0]["window"] == {"start_ns": 0, "end_ns": 60 * s}
    assert agent.watch.queued is None and list(agent.watch.due) == [(30 * s, 90 * s)]  # next


class _Busy:
    """A watch worker still calibrating (what ``WatchRunner._poll`` asks of it)."""

    def poll(self) -> None:
        return None


def test_windows_passing_while_the_worker_is_busy_wait_for_it_in_order(tmp_path: Path) -> None:
    from agent.watch.runner import BACKLOG

    now = [0]
    agent, _ = _agent(tmp_path, "propose", clock_ns=lambda: now[0])
    s = 1_000_000_000
    _circle(agent, 0.0, 45.0)
    agent.watch.worker = _Busy()  # a busy computer: the last window is still calibrating
    for end_s in range(60, 60 + 15 * (BACKLOG + 1), 15):
        _circle(agent, end_s - 14.96, end_s)
        now[0] = end_s * s
        agent.watch.step()
    ends = [60 + 15 * k for k in range(BACKLOG + 1)]
    assert agent.watch.queued == ((ends[0] - 60) * s, ends[0] * s)
    # The newest wait behind it; one window more than the backlog: the oldest after it went.
    assert [w for w, _ in agent.watch.backlog] == [((e - 60) * s, e * s) for e in ends[2:]]
    agent.watch.worker = None  # it finished: the waiting windows go to the worker in order
    now[0] = (ends[-1] + 5) * s
    judged = []
    for _ in range(BACKLOG):
        agent.watch.step()  # one launch a turn
        last = agent.watch.store.entry(agent.watch.last["id"])
        judged.append(last["window"]["end_ns"] // s)
    assert judged == [ends[0], *ends[2:]], judged  # no data recorded here: each insufficient
    assert agent.watch.queued is None and not agent.watch.backlog
