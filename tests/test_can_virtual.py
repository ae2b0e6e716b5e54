"""The driver as a Source on python-can's virtual bus: the fake robot in, joint states out."""

from __future__ import annotations

import contextlib
import math
import time
import uuid
from collections.abc import Iterator
from typing import Any

import can
import numpy as np
import pytest

from drivers.can.config import CanConfig, load_dbc
from drivers.can.fake import JointFrameEncoder, joint_arrays, publish
from drivers.can.source import BACKOFF, CanJointSource
from drivers.source import LogMessage
from tests.timing import collect, most_attempts, until

NAMES = ("front_wheel", "steering")
TICK = 2 * math.pi / 163840
STEER_Q = math.radians(0.01) / 2 + 1e-12
PART = slice(1000, 1300)  # 12 s of driving and steering


def _virtual_config() -> CanConfig:
    return CanConfig().with_bus(interface="virtual", channel=f"selfcal-{uuid.uuid4().hex}")




def _wait_connected(src: CanJointSource, timeout: float = 5.0) -> None:
    deadline = time.monotonic() + timeout
    while not src.stats()["connected"]:
        assert time.monotonic() < deadline, "the source did not open its bus"
        time.sleep(0.01)


def _play(
    src: CanJointSource, channel: str, stamps: np.ndarray, first: np.ndarray,
    second: np.ndarray, counter_start: Any,
) -> tuple[list[LogMessage], list[LogMessage], dict[str, int]]:
    """Publish two joints' samples on the virtual bus to ``src`` (at once, not paced): its
    joint states (one per sample), its raw frames (two per sample) and its stats."""
    src.start()
    try:
        _wait_connected(src)
        with can.Bus(interface="virtual", channel=channel, preserve_timestamps=True) as bus:
            enc = JointFrameEncoder(src.config, load_dbc(src.config), counter_start=counter_start)
            assert publish(bus, enc, stamps, first, second, speed=math.inf) == len(stamps)
            got = collect(src, "/joint_states", len(stamps))
        stats = src.stats()
    finally:
        src.stop()
    joints = [m for m in got if m.topic == "/joint_states"]
    frames = [m for m in got if m.topic == "/can/frames"]
    assert len(joints) == len(stamps) and len(frames) == 2 * len(stamps)
    return joints, frames, stats


@pytest.fixture(scope="module")
def sample(sample_tricycle: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    stamps, wheel, steering = joint_arrays(sample_tricycle)
    return stamps[PART], wheel[PART], steering[PART]


def test_virtual_robot_to_joint_states_across_an_int32_wrap(sample: tuple) -> None:
    config = _virtual_config()
    stamps, wheel, steering = sample
    joints, frames, stats = _play(
        CanJointSource(config, NAMES), config.bus["channel"], stamps, wheel, steering,
        2**31 - 600_000 - round(wheel[0] / TICK),
    )
    assert stats["wraps"] == 1 and stats["samples"] == len(stamps) and stats["unpaired"] == 0
    assert [m.message["name"] for m in joints[:1]] == [list(NAMES)]
    pos = np.array([m.message["position"] for m in joints])
    got_stamps = np.array([m.stamp_ns for m in joints])
    assert np.abs(got_stamps - stamps).max() < 1000
    assert np.abs((pos[:, 0] - pos[0, 0]) - (wheel - wheel[0])).max() < TICK
    assert np.abs(pos[:, 1] - steering).max() <= STEER_Q
    raw = frames[0].message
    assert (raw["id"], raw["dlc"], raw["is_extended"], len(raw["data"])) == (0x181, 8, False, 8)


@contextlib.contextmanager
def _tricycle_on_a_virtual_bus() -> Iterator[tuple[CanJointSource, can.BusABC, JointFrameEncoder]]:
    """A started tricycle source, the robot's side of its virtual bus, and an encoder."""
    config = _virtual_config()
    src = CanJointSource(config, NAMES)
    src.start()
    try:
        _wait_connected(src)
        with can.Bus(
            interface="virtual", channel=config.bus["channel"], preserve_timestamps=True
        ) as robot:
            yield src, robot, JointFrameEncoder(config, load_dbc(config))
    finally:
        src.stop()


def test_bad_frames_on_the_bus_are_counted_and_decoding_goes_on(sample: tuple) -> None:
    stamps, wheel, steering = sample
    rng = np.random.default_rng(4)
    with _tricycle_on_a_virtual_bus() as (src, robot, enc):
        for k in range(60):
            t = stamps[k] * 1e-9
            for msg in enc.frames(wheel[k], steering[k], t):
                robot.send(msg)
            junk = [
                can.Message(
                    timestamp=t,
                    arbitration_id=int(rng.integers(0x200, 0x7FF)),
                    is_extended_id=False,
                    data=rng.bytes(8),
                ),
                can.Message(
                    timestamp=t,
                    arbitration_id=0x181,
                    is_extended_id=False,
                    data=rng.bytes(int(rng.integers(0, 8))),
                ),
                can.Message(
                    timestamp=t, arbitration_id=0x40, is_error_frame=True, data=bytes(8)
                ),
            ]
            robot.send(junk[k % 3])
        got = collect(src, "/can/frames", 180)
        stats = src.stats()
    assert sum(m.topic == "/joint_states" for m in got) == 60
    assert (stats["unknown_id"], stats["wrong_dlc"], stats["error_frames"]) == (20, 20, 20)
    assert stats["bus_off"] == 20 and stats["frames"] == 180
    assert stats["internal_errors"] == 0 and stats["bus_lost"] == 0


def test_a_bus_that_cannot_open_is_retried_and_stop_is_prompt() -> None:
    # This machine's kernel has no SocketCAN: python-can raises a bare OSError.
    src = CanJointSource(CanConfig().with_bus(interface="socketcan", channel="can9"), NAMES)
    cpu = time.process_time()
    started = time.monotonic()
    src.start()
    until(lambda: src.stats()["open_failures"] >= 2)
    t0 = time.monotonic()
    src.stop()
    stopped = time.monotonic()
    assert stopped - t0 < 5.0  # not the 5 s back-off it was in
    stats = src.stats()
    assert stats["connected"] == 0
    assert 2 <= stats["open_failures"] <= most_attempts(stopped - started, *BACKOFF)
    assert "can9" in src.last_error
    assert time.process_time() - cpu < 0.5  # back-off, not a spin
    assert src.read(0.01) == []


def test_stale_steering_is_flagged_in_stats(sample: tuple) -> None:
    stamps, wheel, steering = sample
    with _tricycle_on_a_virtual_bus() as (src, robot, enc):
        for k in range(20):
            frames = enc.frames(wheel[k], steering[k], stamps[k] * 1e-9)
            for msg in frames if k < 5 else frames[:1]:  # the steering sensor falls silent
                robot.send(msg)
        got = collect(src, "/can/frames", 25)
        stats = src.stats()
    assert sum(m.topic == "/joint_states" for m in got) == 5  # no sample invented
    assert stats["steering_stale"] == 1 and stats["stale_episodes"] == 1
    assert stats["unpaired"] == 14


DIFF_CAN = """
[can]
interface = "virtual"
channel = "{channel}"
dbc = "{dbc}"
[can.joints.left]
kind = "counter"
message = "LeftTPDO1"
signal = "PositionActual"
counts_per_rev = 8192
gear_ratio = 20
[can.joints.right]
kind = "counter"
message = "RightTPDO1"
signal = "PositionActual"
counts_per_rev = 8192
gear_ratio = 20
"""


def test_differential_robot_records_both_wheels_across_their_wraps(tmp_path, sample_data) -> None:
    from agent.robotfile import load_robot
    from drivers.can.config import DIFFERENTIAL_DBC
    from drivers.can.source import source_from_robot

    robot = tmp_path / "robot.toml"
    channel = f"selfcal-{uuid.uuid4().hex}"
    text = (sample_data / "sample_differential.robot.toml").read_text()
    robot.write_text(text + DIFF_CAN.format(channel=channel, dbc=DIFFERENTIAL_DBC.name))
    (tmp_path / DIFFERENTIAL_DBC.name).write_text(DIFFERENTIAL_DBC.read_text())
    spec = load_robot(robot)
    stamps, left, right = joint_arrays(
        str(sample_data / "sample_differential.mcap"), ("left_wheel", "right_wheel")
    )
    stamps, left, right = stamps[PART], left[PART], right[PART]
    assert abs(left[-1] - left[0]) > 10 * TICK and abs(right[-1] - right[0]) > 10 * TICK
    mid = len(stamps) // 2  # each counter passes its int32 end half way (left), later (right)
    start = {
        "left": 2**31 - round(left[mid] / TICK),
        "right": 2**31 - round(right[mid + 50] / TICK),
    }
    joints, frames, stats = _play(source_from_robot(spec), channel, stamps, left, right, start)
    assert {m.message["id"] for m in frames} == {0x181, 0x183}
    assert stats["left_wraps"] == 1 and stats["right_wraps"] == 1 and stats["wraps"] == 2
    assert stats["samples"] == len(stamps) and stats["unpaired"] == 0
    assert joints[0].message["name"] == ["left_wheel", "right_wheel"]
    pos = np.array([m.message["position"] for m in joints])
    for k, truth in enumerate((left, right)):
        assert np.abs((pos[:, k] - pos[0, k]) - (truth - truth[0])).max() < TICK
