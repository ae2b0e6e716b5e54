"""`selfcal trigger`, `selfcal watch` and `selfcal zenoh-acl` as processes, against the stub."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
import time

import pytest

from agent.rig import free_port
from tests.zenoh_harness import ROOT, env, peer_config, selfcal, stub, write_config


@pytest.fixture(scope="module")
def endpoint(tmp_path_factory):
    port = free_port()
    cfg = write_config(tmp_path_factory.mktemp("zenoh") / "robot.json5", peer_config(port))
    with stub(cfg, "r1", "--job-seconds", "0.4"):
        yield f"tcp/127.0.0.1:{port}"


def test_no_agent_no_answer():
    start = time.monotonic()
    done = selfcal("trigger", "r1", "--arm", "--connect", f"tcp/127.0.0.1:{free_port()}",
                   "--timeout", "1")
    assert done.returncode == 4
    assert "no answer: robot not reachable or not authorised" in done.stderr
    assert time.monotonic() - start < 8


def test_unknown_robot_no_answer(endpoint):
    done = selfcal("trigger", "nobody", "--cancel", "--connect", endpoint, "--timeout", "1")
    assert done.returncode == 4 and "no answer" in done.stderr


def test_wait_accepted(endpoint):
    done = selfcal("trigger", "r1", "--calibrate", "60", "--wait", "--connect", endpoint,
                   "--wait-timeout", "10")
    assert done.returncode == 0, done.stdout + done.stderr
    lines = done.stdout.splitlines()
    assert lines[0].startswith("accepted: calibrating (job job-")
    assert any(line.startswith("progress: calibrating: solving 70%") for line in lines)
    assert any(line.startswith("result: cal-") and "accepted" in line for line in lines)
    assert "wheel_diameter=" in done.stdout and "mm" in done.stdout


def test_wait_rejected_json(endpoint):
    done = selfcal("trigger", "r1", "--calibrate", "5", "--wait", "--json", "--connect",
                   endpoint, "--wait-timeout", "10")
    assert done.returncode == 1, done.stdout + done.stderr
    events = [json.loads(line) for line in done.stdout.splitlines()]
    assert events[0]["event"] == "reply" and events[0]["accepted"] is True
    assert events[-1]["event"] == "result" and events[-1]["accepted"] is False
    assert events[-1]["job"] == events[0]["job"]


def test_apply_and_refusals(endpoint):
    done = selfcal("trigger", "r1", "--apply", "cal-0", "--wait", "--connect", endpoint)
    assert done.returncode == 0 and "cal-0 is in force" in done.stdout, done.stderr
    done = selfcal("trigger", "r1", "--apply", "cal-1", "--connect", endpoint)
    assert done.returncode == 1 and done.stdout.startswith("refused: calibration cal-1 was")
    done = selfcal("trigger", "r1", "--calibrate", "1e9", "--connect", endpoint)
    assert done.returncode == 1 and "seconds must be in" in done.stdout
    done = selfcal("trigger", "r1", "--cancel", "--json", "--connect", endpoint)
    assert done.returncode == 1 and json.loads(done.stdout)["reason"] == "nothing to cancel"


def test_bad_input():
    done = selfcal("trigger", "r/1", "--arm")
    assert done.returncode == 2 and "key chunk" in done.stderr
    done = selfcal("trigger", "r1", "--arm", "--connect", "not an endpoint")
    assert done.returncode == 2


def test_watch_once(endpoint):
    done = selfcal("watch", "--once", "--connect", endpoint)
    assert done.returncode == 0, done.stderr
    header, row = done.stdout.splitlines()[:2]
    assert header.split()[:3] == ["ROBOT", "ALIVE", "STATE"]
    assert row.split()[:2] == ["r1", "yes"] and "cal-" in row
    done = selfcal("watch", "r$*", "--once", "--connect", endpoint)
    assert "r1" in done.stdout
    done = selfcal("watch", "x*", "--once", "--connect", endpoint)
    assert "(no robot seen)" in done.stdout


def test_watch_lines_when_not_a_terminal(endpoint):
    done = selfcal("watch", "--seconds", "1.5", "--connect", endpoint)
    assert done.returncode == 0 and "robot=r1" in done.stdout and "alive=yes" in done.stdout


def test_zenoh_acl_command():
    done = selfcal("zenoh-acl", "r1", "--technician", "alice", "--fleet", "ops")
    assert done.returncode == 0
    body = json.loads(done.stdout.split("\n", 1)[1])
    assert body["access_control"]["default_permission"] == "deny"


def test_commands_import_nothing_heavy():
    """What the command modules import at load time: none of the heavy packages (their
    time is ``bench/``'s, and ``tests/test_cli_startup.py``'s for ``selfcal --help``)."""
    code = ("import sys; "
            "before = set(sys.modules); "
            "import agent.commands.trigger, agent.commands.watch, agent.commands.zenoh_acl; "
            "print(sorted(set(sys.modules) - before))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env(),
                         cwd=ROOT, timeout=30, check=True).stdout
    loaded = set(ast.literal_eval(out.strip()))
    assert {"agent.commands.trigger", "agent.commands.watch"} <= loaded, loaded
    heavy = {"zenoh", "numpy", "scipy", "pydantic", "mcap", "can", "calib"}
    found = sorted(m for m in loaded if m.split(".")[0] in heavy
                   or m == "agent.api" or m.startswith("agent.api."))
    assert found == [], found
