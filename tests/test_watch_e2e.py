"""End to end, each part its own process: the drift watch on ordinary driving.

Two robots at once on loopback, each a virtual robot (``selfcal fake-robot``, one clock for
its NAV350 and CAN bus), its own ``selfcal agent`` and a Zenoh subscriber (this test):
- ``knocked``: ordinary driving (shunting, circles of 2 m and 1.2 m one way, straights,
  a person walking by) whose laser is knocked by 1.5 deg and 5 mm part-way; mode ``auto``.
  A drift naming laser_yaw is confirmed on ``selfcal/R/drift`` within 2 minutes of driving
  after the knock, its estimate within the engine's tolerance of the new truth, no window
  ending before the knock is a drift; it is applied (history trigger ``drift``) and the
  next window is consistent with it.
- ``healthy``: the same kind of drive, laser untouched (mode ``propose``): windows are
  judged, none of them ``drift``.
Both robots start correctly calibrated (the robot file's ``[initial]`` is the truth before
the knock); the watch runs with its default windows.
"""

from __future__ import annotations

import json
import math
import queue
import time
from pathlib import Path

from agent import rig
from contract.log import topic_messages
from drivers.sim import drive as legs
from drivers.sim.knock import Knock
from drivers.sim.simulate import REFERENCE, SimConfig, simulate, write
from drivers.sim.truth import TOLERANCE

KNOCK_S = 75.0  # s into the drive


def _world(tmp: Path, name: str, loops: int, knock: Knock | None, mode: str, seed: int):
    initial = dict(REFERENCE["tricycle"]["initial"])
    config = SimConfig(seed=seed, drive=legs.ordinary_driving(loops), people=1, truth=initial,
                       knock=knock)
    sim = write(simulate(config), tmp / name / "sim", name)
    fake, info = rig.start_fake_robot(sim["log"], sim["robot"], tmp / name, start_in_s=8.0)
    endpoint = f"tcp/127.0.0.1:{rig.free_port()}"
    state = tmp / name / "state"
    robot = rig.agent_robot_file(
        sim["robot"], tmp / name / "agent.toml", nav350_port=info["nav350_port"],
        can_port=info["can_port"], state_dir=state, listen=endpoint,
        extra=f'[agent.watch]\nmode = "{mode}"\n',
    )
    agent = rig.start_agent(robot, state, tmp / name)
    return {"sim": sim, "info": info, "endpoint": endpoint, "children": [fake, agent],
            "truth": json.loads(sim["truth"].read_text())}


def _watch(name: str, world: dict) -> rig.Watcher:
    watcher = rig.Watcher(name, world["endpoint"], timeout=60.0)
    watcher._subs.append(
        watcher.session.declare_subscriber(watcher.keys.drift, watcher._on("drift"))
    )
    return watcher


def _host_s(world: dict, log_ns: int) -> float:
    """Epoch s at which log time ``log_ns`` played."""
    return world["info"]["start_at"] + (log_ns - world["info"]["log_t0_ns"]) / 1e9


def _windows(watcher: rig.Watcher, name: str) -> list[dict]:
    body = watcher.query(f"selfcal/{name}/watch?limit=200", timeout=10.0)
    assert body is not None and "windows" in body, body
    return body["windows"]


def test_a_knocked_laser_is_confirmed_applied_and_a_healthy_robot_raises_nothing(
    tmp_path: Path,
) -> None:
    knocked = _world(tmp_path, "knocked", 3, Knock(KNOCK_S, math.radians(1.5), 0.005), "auto", 4)
    healthy = _world(tmp_path, "healthy", 2, None, "propose", 5)
    worlds = (knocked, healthy)
    watchers = []
    try:
        watchers = [_watch("knocked", knocked), _watch("healthy", healthy)]
        events: queue.Queue = watchers[0].events
        knock_at = _host_s(knocked, knocked["truth"]["knock_ns"])
        drift = applied = None
        deadline = knock_at + 600.0  # generous: a busy machine calibrates windows later
        while time.time() < deadline and applied is None:
            try:
                kind, body = events.get(timeout=1.0)
            except queue.Empty:
                continue
            if kind == "drift" and drift is None:
                drift = body
            if kind == "calibration" and body.get("trigger") == "drift":
                applied = body
        for w in worlds:
            for child in w["children"]:
                assert child.alive(), child.tail()
        assert drift is not None, knocked["children"][1].tail()
        # Confirmed within 2 minutes of driving after the knock, naming the laser's yaw: by
        # windows of the drive (the host clock the drive plays on) ending by then, however
        # long a busy machine took to calibrate them.
        ends = {w["id"]: w["window"]["end_ns"] / 1e9 for w in _windows(watchers[0], "knocked")}
        drift_at = max(ends[i] for i in drift["watch"])
        print(f"drift confirmed by a window ending {drift_at - knock_at:.1f} s after the knock: "
              f"{drift}")
        for w in reversed(_windows(watchers[0], "knocked")):  # shown if an assertion fails
            print(f"window ending {w['window']['end_ns'] / 1e9 - knock_at:+7.1f} s from the "
                  f"knock, judged {w['created']}: {w['verdict']} {'; '.join(w['reasons'])}")
        assert drift_at - knock_at < 120.0, drift_at - knock_at
        assert "laser_yaw" in drift["drifted"], drift
        assert drift["schema"] == 1 and drift["robot"] == "knocked" and drift["mode"] == "auto"
        assert drift["in_force"] == "robot_file" and len(drift["watch"]) >= 2
        after = knocked["truth"]["true_after"]
        err = drift["estimate"]["laser_yaw"] - after["laser_yaw"]
        assert abs(err) <= TOLERANCE["laser_yaw"], math.degrees(err)
        assert abs(drift["estimate"]["laser_x"] - after["laser_x"]) <= TOLERANCE["laser_x"]
        # Applied: the history entry's trigger is drift, and it is the calibration in force.
        assert applied is not None, knocked["children"][1].tail()
        assert applied["accepted"] and drift["applied"] == applied["id"]
        current = watchers[0].query("selfcal/knocked/calibration")
        assert current["id"] == applied["id"] and current["trigger"] == "drift"
        # The next window is judged against it, and is consistent.
        applied_at = time.time()
        nxt = None
        while time.time() < applied_at + 300.0 and nxt is None:  # generous, as above
            later = [w for w in _windows(watchers[0], "knocked")
                     if w["in_force"] == applied["id"] and w["verdict"] != "insufficient"]
            nxt = later[-1] if later else None
            time.sleep(2.0)
        assert nxt is not None and nxt["verdict"] == "consistent", nxt
        for w in reversed(_windows(watchers[0], "knocked")):
            print(f"window ending {w['window']['end_ns'] / 1e9 - knock_at:+7.1f} s from the "
                  f"knock, judged {w['created']}: {w['verdict']} {'; '.join(w['reasons'])}")
        # No drift on a window ending before the knock; some were judged before it.
        windows = _windows(watchers[0], "knocked")
        before = [w for w in windows if w["window"]["end_ns"] / 1e9 < knock_at]  # host clock
        assert before and all(w["verdict"] != "drift" for w in before), before
        assert any(w["verdict"] == "consistent" for w in before), before
        status = watchers[0].query("selfcal/knocked/status")
        assert status["watch"]["mode"] == "auto" and status["watch"]["last"] is not None
        # The healthy robot: windows judged, none of them drift, nothing announced.
        windows = _windows(watchers[1], "healthy")
        judged = [w for w in windows if w["verdict"] == "consistent"]
        assert len(judged) >= 3, [(w["verdict"], w["reasons"]) for w in windows]
        assert all(w["verdict"] != "drift" for w in windows), windows
        assert all(k != "drift" for k, _ in list(watchers[1].events.queue))
        # The journal warned; the event stream recorded every verdict and the drift.
        judged = {w["id"]: w["verdict"] for w in _windows(watchers[0], "knocked")}
        agent = knocked["children"][1]
        assert agent.stop() == 0
        journal = agent.output.read_text()
        assert "WARNING selfcal.agent.watch: calibration drift confirmed" in journal
        logs = sorted((tmp_path / "knocked" / "state" / "logs").glob("*.mcap"))
        events = [json.loads(m.data) for f in logs for m in topic_messages(f, "/selfcal/events")]
        recorded = {e["id"]: e["verdict"] for e in events if e["kind"] == "watch"}
        assert judged and all(recorded.get(i) == v for i, v in judged.items()), (recorded, judged)
        assert [e["watch"] for e in events if e["kind"] == "drift"] == [drift["watch"]]
    finally:
        for watcher in watchers:
            watcher.close()
        for w in worlds:
            for child in reversed(w["children"]):
                child.kill()
