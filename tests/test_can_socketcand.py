"""Frames across a real loopback socket: the fake socketcand server and python-can's client."""

from __future__ import annotations

import math
import time
from pathlib import Path

import can
import numpy as np
import pytest

from drivers.can.bus import BusOpenError, open_bus
from drivers.can.config import CanConfig, load_dbc
from drivers.can.fake import JointFrameEncoder, joint_arrays, publish
from drivers.can.socketcand import SocketcandServer, parse_send
from drivers.can.source import CanJointSource
from drivers.source import LogMessage
from tests.processes import fake_can
from tests.timing import collect

NAMES = ("front_wheel", "steering")
TICK = 2 * math.pi / 163840
STEER_Q = math.radians(0.01) / 2 + 1e-12
ROOT = Path(__file__).resolve().parents[1]


def _config(port: int) -> CanConfig:
    return CanConfig().with_bus(interface="socketcand", host="127.0.0.1", port=port, channel="can0")




def _joints(got: list[LogMessage], into: list[LogMessage]) -> int:
    new = [m for m in got if m.topic == "/joint_states"]
    into += new
    return len(new)


def _until(cond, timeout: float = 5.0) -> None:  # noqa: ANN001
    deadline = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < deadline, "condition not reached in time"
        time.sleep(0.02)


@pytest.fixture(scope="module")
def sample(sample_tricycle: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    stamps, wheel, steering = joint_arrays(sample_tricycle)
    part = slice(2000, 2250)
    return stamps[part], wheel[part], steering[part]


def test_server_relays_between_python_can_clients() -> None:
    with SocketcandServer() as srv:
        a = can.Bus(interface="socketcand", host="127.0.0.1", port=srv.port, channel="can0")
        b = can.Bus(interface="socketcand", host="127.0.0.1", port=srv.port, channel="can0")
        try:
            assert srv.wait_for_client(2.0)
            time.sleep(0.1)  # both clients past their handshake
            a.send(can.Message(arbitration_id=0x181, is_extended_id=False, data=bytes(range(8))))
            a.send(can.Message(arbitration_id=0x1ABCDEF, is_extended_id=True, data=b""))
            one, two = b.recv(2.0), b.recv(2.0)
            assert a.recv(0.1) is None  # a sender does not hear itself
        finally:
            a.shutdown()
            b.shutdown()
    assert (one.arbitration_id, one.is_extended_id, bytes(one.data)) == (
        0x181,
        False,
        bytes(range(8)),
    )
    assert (two.arbitration_id, two.is_extended_id, two.dlc) == (0x1ABCDEF, True, 0)
    assert abs(one.timestamp - time.time()) < 5.0
    assert srv.counts["frames_in"] == 2


def test_server_is_loopback_only_and_checks_commands() -> None:
    with pytest.raises(ValueError, match="loopback"):
        SocketcandServer(host="0.0.0.0")
    assert parse_send("send 182 4 10 27 0 0").data == b"\x10\x27\x00\x00"
    for bad in ("send 182 4 10 27", "send 800 0", "send 181 9 " + "0 " * 9, "frame 1 2"):
        with pytest.raises(ValueError):
            parse_send(bad)
    for bad, says in (("send -1 0", "identifier and dlc"), ("send 0x10 0", "identifier and dlc"),
                      ("send 1_0 0", "identifier and dlc"), ("send 181 1 100", "data bytes"),
                      ("send 181 1 -1", "data bytes")):
        with pytest.raises(ValueError, match=says):
            parse_send(bad)


def test_wrong_channel_or_no_server_is_a_clear_error() -> None:
    with SocketcandServer(channel="can0") as srv:
        with pytest.raises(BusOpenError, match="can7"):
            open_bus(_config(srv.port).with_bus(channel="can7").bus)
        port = srv.port
    t0 = time.monotonic()
    with pytest.raises(BusOpenError, match=f"127.0.0.1:{port}"):
        open_bus(_config(port).bus)
    assert time.monotonic() - t0 < 10.0  # refused at once, not a hang


def test_robot_over_socketcand_to_joint_states_across_a_wrap(sample: tuple) -> None:
    stamps, wheel, steering = sample
    with SocketcandServer(keep_stamps=True) as srv:
        config = _config(srv.port)
        src = CanJointSource(config, NAMES)
        src.start()
        try:
            assert srv.wait_for_client(5.0)
            start = 2**31 - 300_000 - round(wheel[0] / TICK)
            enc = JointFrameEncoder(config, load_dbc(config), counter_start=start)
            publish(srv, enc, stamps, wheel, steering, speed=math.inf)
            srv.error_frame(0x40)
            got = collect(src, "/can/frames", 2 * len(stamps) + 1)
            stats = src.stats()
        finally:
            src.stop()
    joints = [m for m in got if m.topic == "/joint_states"]
    assert len(joints) == len(stamps)
    assert stats["wraps"] == 1 and stats["bus_off"] == 1 and stats["bus_lost"] == 0
    pos = np.array([m.message["position"] for m in joints])
    got_stamps = np.array([m.stamp_ns for m in joints])
    assert np.abs(got_stamps - stamps).max() < 2000  # the protocol carries microseconds
    assert np.abs((pos[:, 0] - pos[0, 0]) - (wheel - wheel[0])).max() < TICK
    assert np.abs(pos[:, 1] - steering).max() <= STEER_Q


def test_garbage_and_a_dead_server_reconnect_without_spinning(sample: tuple) -> None:
    stamps, wheel, steering = sample
    srv = SocketcandServer().start()
    port = srv.port
    config = _config(port)
    wrap_at = round((wheel[19] + wheel[20]) / 2 / TICK)  # the counter wraps while we are away
    enc = JointFrameEncoder(config, load_dbc(config), counter_start=2**31 - wrap_at)
    src = CanJointSource(config, NAMES)
    joints: list[LogMessage] = []
    src.start()
    try:
        assert srv.wait_for_client(5.0)
        publish(srv, enc, stamps[:10], wheel[:10], steering[:10], speed=math.inf)
        assert _joints(collect(src, "/joint_states", 10), joints) == 10
        srv.send_text("< frame XYZ not-a-time 00 >")  # python-can's client raises on this
        _until(lambda: src.stats()["opens"] == 2 and src.stats()["connected"])
        assert srv.wait_for_client(5.0)
        publish(srv, enc, stamps[10:20], wheel[10:20], steering[10:20], speed=math.inf)
        assert _joints(collect(src, "/joint_states", 10), joints) == 10

        srv.stop()  # the server dies: the client sees a closed socket
        _until(lambda: src.stats()["bus_lost"] == 2)
        cpu = time.process_time()
        time.sleep(1.0)
        assert time.process_time() - cpu < 0.3  # back-off, no spin on a dead socket
        assert src.stats()["open_failures"] >= 1 and not src.stats()["connected"]

        srv = SocketcandServer(port=port).start()  # it comes back on the same port
        assert srv.wait_for_client(8.0)
        publish(srv, enc, stamps[20:30], wheel[20:30], steering[20:30], speed=math.inf)
        assert _joints(collect(src, "/joint_states", 10), joints) == 10
        assert src.stats()["internal_errors"] == 0
    finally:
        src.stop()
        srv.stop()
    pos = np.array([m.message["position"] for m in joints])
    assert np.abs((pos[:, 0] - pos[0, 0]) - (wheel[:30] - wheel[0])).max() < TICK  # continuous


def test_fake_can_command_in_its_own_process(sample_tricycle: str) -> None:
    stamps, wheel, steering = joint_arrays(sample_tricycle)
    first, count = 1500, 60
    start = 2**31 - 100_000 - round(wheel[first] / TICK)
    args = ("--log", sample_tricycle, "--start", str(first), "--count", str(count),
            "--speed", "4", "--counter-start", str(start))
    with fake_can(*args) as (proc, port):
        src = CanJointSource(_config(port), NAMES)
        src.start()
        try:
            got = collect(src, "/joint_states", count, timeout=15.0)
            stats = src.stats()
        finally:
            src.stop()
        assert proc.wait(timeout=10) == 0
    joints = [m for m in got if m.topic == "/joint_states"]
    assert len(joints) == count and stats["wraps"] == 1
    pos = np.array([m.message["position"] for m in joints])
    part = slice(first, first + count)
    assert np.abs((pos[:, 0] - pos[0, 0]) - (wheel[part] - wheel[first])).max() < TICK
    assert np.abs(pos[:, 1] - steering[part]).max() <= STEER_Q
    dt = np.diff([m.stamp_ns for m in joints]) * 1e-9
    assert np.all(dt > 0) and np.median(dt) == pytest.approx(0.040 / 4, rel=0.5)
