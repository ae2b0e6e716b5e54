"""`selfcal doctor` against the fakes, every part its own process on loopback: all ok on a
healthy virtual robot, then each failure injected (unreachable, wrong password, wrong mode,
no CAN frames, undecodable frames, steering out of range, state dir unwritable, Zenoh
endpoint taken, bad robot file) gives its FAIL line, a fix and exit 3; bad input exits 2."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from agent.rig import free_port
from tests.processes import read_line, stop
from tests.test_new_user import REPO, selfcal

SECONDS = "1.5"


def _spawn(*args: object) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "agent.cli", *map(str, args)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=REPO,
        env=dict(os.environ, PYTHONPATH=str(REPO)),
    )


@pytest.fixture(scope="module")
def sim(sim_logs):
    from drivers.sim.manoeuvre import Spiral

    return sim_logs(model="tricycle", seed=5, people=0, spiral=Spiral(turns=0.5))


@pytest.fixture
def robot(sim, tmp_path) -> Iterator[dict]:
    """A virtual robot (fake-robot: NAV350 + CAN on one clock), playing when yielded (one
    per test: in any test order the drive is under way)."""
    ready = tmp_path / "ready.json"
    proc = _spawn("fake-robot", "--log", sim["log"], "--robot", sim["robot"], "--nav350-port",
                  0, "--can-port", 0, "--ready-file", ready, "--start-at", time.time() + 4)
    try:
        deadline = time.monotonic() + 90
        while not ready.exists() and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.1)
        assert ready.exists(), proc.stdout.read() if proc.poll() is not None else "no ready file"
        info = json.loads(ready.read_text())
        while time.time() < info["start_at"] + 0.5:  # the drive is playing
            time.sleep(0.1)
        yield info
    finally:
        stop(proc, 20.0)


@pytest.fixture(scope="module")
def fake_nav350() -> Iterator[callable]:
    """Factory: a fake-nav350 process with options; returns its port."""
    procs = []

    def start(*options: str) -> int:
        proc = _spawn("fake-nav350", "--port", 0, *options)
        procs.append(proc)
        line = read_line(proc)
        assert "listening on" in line, line
        return int(line.split("127.0.0.1:")[1].split()[0])

    yield start
    for proc in procs:
        stop(proc, 20.0)


def robot_file(sim, path: Path, extra: str, state: Path | None = None,
               time_offset: bool = True) -> Path:
    text = sim["robot"].read_text()
    if time_offset:  # what selfcal init writes for a NAV350
        text = text.replace("[bounds]", "[bounds]\ntime_offset = 0.1", 1)
        text = text.replace("[initial]", "[initial]\ntime_offset = 0.0", 1)
    state = state or path.parent / "state"
    text += (f'\n[agent]\nstate_dir = "{state}"\n'
             f'[zenoh]\nlisten = ["tcp/127.0.0.1:{free_port()}"]\n{extra}')
    path.write_text(text)
    return path


def nav_section(port: int, password: str = "F4724744") -> str:
    return f'[nav350]\nhost = "127.0.0.1"\nport = {port}\npassword = "{password}"\n'


def can_section(port: int, steering_unit: str = "deg") -> str:
    return (f'[can]\ninterface = "socketcand"\nhost = "127.0.0.1"\nport = {port}\n'
            f'channel = "can0"\n[can.steering]\nunit = "{steering_unit}"\n')


def doctor(robot: Path, *extra: object) -> tuple[int, dict]:
    proc = selfcal("doctor", "--robot", robot, "--seconds", SECONDS, "--json", *extra)
    assert "Traceback" not in proc.stderr, proc.stderr
    doc = json.loads(proc.stdout)
    assert doc["exit"] == proc.returncode
    return proc.returncode, {c["name"]: c for c in doc["checks"]}


def only_fail(checks: dict, name: str, phrase: str) -> dict:
    c = checks[name]
    assert c["status"] == "FAIL", c
    assert phrase in c["reason"], c
    assert c["fix"], c
    return c


def test_healthy_virtual_robot_is_all_ok(sim, robot, tmp_path):
    path = robot_file(sim, tmp_path / "r.toml",
                      nav_section(robot["nav350_port"]) + can_section(robot["can_port"]))
    code, checks = doctor(path)
    bad = {k: c for k, c in checks.items() if c["status"] != "ok"}
    assert code == 0 and not bad, bad
    for name in ("robot file", "nav350 reachable", "nav350 login", "nav350 navigation mode",
                 "nav350 scans", "nav350 clock", "nav350 latency", "nav350 time offset",
                 "can frames", "can errors", "can wheel", "can steering", "can wheel counting",
                 "can steering range", "clocks", "state_dir", "zenoh"):
        assert name in checks, name
    assert checks["nav350 scans"]["values"]["rate_hz"] == pytest.approx(8.0, rel=0.05)
    assert checks["can wheel"]["values"]["rate_hz"] == pytest.approx(25.0, rel=0.2)
    assert checks["can wheel counting"]["values"]["turned_rad"] > 0.1  # the robot drives
    assert 0 < checks["nav350 latency"]["values"]["latency_s"] < 0.02
    # The text form: one line per check, a summary, the same exit code.
    proc = selfcal("doctor", "--robot", path, "--seconds", SECONDS)
    assert proc.returncode == 0 and proc.stdout.splitlines()[-1].endswith("0 warn, 0 FAIL")
    assert proc.stdout.count("\nok    ") >= len(checks) - 1


def test_fixed_time_offset_is_a_warning(sim, fake_nav350, tmp_path):
    path = robot_file(sim, tmp_path / "r.toml", nav_section(fake_nav350()), time_offset=False)
    code, checks = doctor(path)
    assert code == 1
    assert checks["nav350 time offset"]["status"] == "warn"
    assert "[bounds] time_offset = 0.1" in checks["nav350 time offset"]["fix"]


def test_nav350_unreachable(sim, tmp_path):
    path = robot_file(sim, tmp_path / "r.toml", nav_section(free_port()))
    code, checks = doctor(path)
    assert code == 3
    only_fail(checks, "nav350 reachable", "refused")
    assert "nav350 login" not in checks  # nothing checked past the failure


def test_nav350_wrong_password(sim, fake_nav350, tmp_path):
    path = robot_file(sim, tmp_path / "r.toml", nav_section(fake_nav350(), "12345678"))
    code, checks = doctor(path)
    assert code == 3
    c = only_fail(checks, "nav350 login", "refused")
    assert "password" in c["fix"]


def test_nav350_refuses_navigation_mode(sim, fake_nav350, tmp_path):
    path = robot_file(sim, tmp_path / "r.toml", nav_section(fake_nav350("--refuse-navigation")))
    code, checks = doctor(path)
    assert code == 3
    only_fail(checks, "nav350 navigation mode", "refused")


def test_nagle_device_latency_is_reported_without_the_stall(sim, fake_nav350, tmp_path):
    path = robot_file(sim, tmp_path / "r.toml", nav_section(fake_nav350("--nagle")))
    code, checks = doctor(path)
    assert code == 0, checks
    assert checks["nav350 latency"]["values"]["latency_s"] < 0.02  # QUICKACK: no 40 ms


def test_no_can_frames(sim, tmp_path):
    """python-can's virtual bus with nobody sending on it."""
    path = robot_file(sim, tmp_path / "r.toml",
                      f'[can]\ninterface = "virtual"\nchannel = "doctor-{os.getpid()}"\n')
    code, checks = doctor(path)
    assert code == 3
    only_fail(checks, "can frames", "no frame")


def _candump(path: Path, frames: list[tuple[int, bytes]]) -> Path:
    t0 = 1.7e9
    lines = [f"({t0 + k * 0.02:.6f}) can0 {i:03X}#{d.hex().upper()}\n"
             for k, (i, d) in enumerate(frames)]
    path.write_text("".join(lines))
    return path


def _fake_can(candump: Path) -> tuple[subprocess.Popen, int]:
    proc = _spawn("fake-can", "--candump", candump, "--port", 0, "--loop", "--no-wait")
    line = read_line(proc)
    assert "socketcand on" in line, line
    return proc, int(line.split("127.0.0.1:")[1].split()[0])


def test_undecodable_frames(sim, tmp_path):
    # The traction TPDO with 3 data bytes where the DBC has 8; the steering one is fine.
    frames = [(0x181, bytes(3)), (0x182, bytes(4))] * 100
    proc, port = _fake_can(_candump(tmp_path / "bad.log", frames))
    try:
        path = robot_file(sim, tmp_path / "r.toml", can_section(port))
        code, checks = doctor(path)
    finally:
        stop(proc, 20.0)
    assert code == 3
    c = only_fail(checks, "can wheel", "none decoded")
    assert "wrong length" in c["reason"] and "DBC" in c["fix"]
    assert checks["can steering"]["status"] == "ok"


def test_steering_out_of_range(sim, robot, tmp_path):
    """The steering's unit set to rad where the DBC gives degrees: 57 times too large."""
    path = robot_file(sim, tmp_path / "r.toml", can_section(robot["can_port"], "rad"))
    code, checks = doctor(path)
    assert code == 3
    c = only_fail(checks, "can steering range", "beyond +-90 deg")
    assert "unit" in c["fix"]


def test_state_dir_unwritable(sim, fake_nav350, tmp_path):
    path = robot_file(sim, tmp_path / "r.toml", nav_section(fake_nav350()),
                      state=Path("/proc/selfcal-state"))
    code, checks = doctor(path)
    assert code == 3
    only_fail(checks, "state_dir", "cannot write")


def test_zenoh_endpoint_taken(sim, fake_nav350, tmp_path):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen(1)
        port = taken.getsockname()[1]
        path = robot_file(sim, tmp_path / "r.toml", nav_section(fake_nav350()))
        text = path.read_text()
        text = text.replace('listen = ["tcp/127.0.0.1:', f'listen = ["tcp/127.0.0.1:{port}"]\n#')
        path.write_text(text)
        code, checks = doctor(path)
    assert code == 3
    only_fail(checks, "zenoh", "does not open")


def test_zenoh_config_file_bad(sim, fake_nav350, tmp_path):
    (tmp_path / "zenoh.json5").write_text("{ this is not json5 ")
    path = robot_file(sim, tmp_path / "r.toml", nav_section(fake_nav350()))
    text = path.read_text().replace("[zenoh]\n", '[zenoh]\nconfig = "zenoh.json5"\n#', 1)
    path.write_text(text)
    code, checks = doctor(path)
    assert code == 3
    only_fail(checks, "zenoh", "bad configuration")


def test_bad_robot_file_is_a_failure(sim, tmp_path):
    path = tmp_path / "r.toml"
    path.write_text(sim["robot"].read_text() + "\n[nav350]\nport = 2111\n")  # no host
    code, checks = doctor(path)
    assert code == 3
    only_fail(checks, "robot file", "host")


@pytest.mark.parametrize(
    ("args", "phrase"),
    [
        (["--robot", "/nonexistent/robot.toml"], "no such robot file"),
        (["--seconds", "0"], "--seconds"),
        (["--seconds", "x"], "--seconds"),
        ([], "--robot"),
    ],
)
def test_bad_input_exits_2(sim, args, phrase):
    if "--seconds" in args:
        args = ["--robot", sim["robot"], *args]
    proc = selfcal("doctor", *args)
    assert proc.returncode == 2, proc.stderr
    assert phrase in proc.stderr and "Traceback" not in proc.stderr
