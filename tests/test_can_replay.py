"""Recorded CAN logs (candump, asc, blf, MCAP raw frames) replay to the same joint states."""

from __future__ import annotations

import math
import time
import uuid
from pathlib import Path

import can
import numpy as np
import pytest

from contract.log import read_log
from contract.writer import LogWriter
from drivers.can.config import CanConfig, load_dbc, parse_can_section
from drivers.can.fake import JointFrameEncoder, joint_arrays
from drivers.can.joints import JointStream
from drivers.can.replay import ReplayError, decode_frames, read_frames, replay
from drivers.can.source import CanJointSource

NAMES = ("front_wheel", "steering")
TICK = 2 * math.pi / 163840
STEER_Q = math.radians(0.01) / 2 + 1e-12

# candump -L lines written by hand: the int32 counter wraps between the 2nd and 3rd frame.
CANDUMP = """\
(1700000000.000000) can0 181#FEFFFF7F00000000
(1700000000.000400) can0 182#10270000
(1700000000.040000) can0 181#0200008000000000
(1700000000.040300) can0 182#F0D80000
(1700000000.050000) can0 555#DEADBEEF
(1700000000.060000) can0 182#1027
(1700000000.080000) can0 181#0A00008000000000
(1700000000.080200) can0 182#00000000
"""


@pytest.fixture(scope="module")
def frames(
    sample_tricycle: str,
) -> tuple[list[can.Message], tuple[np.ndarray, np.ndarray, np.ndarray]]:
    stamps, wheel, steering = (a[500:800] for a in joint_arrays(sample_tricycle))
    config = CanConfig()
    start = 2**31 - 500_000 - round(wheel[0] / TICK)
    enc = JointFrameEncoder(config, load_dbc(config), counter_start=start)
    msgs = []
    for t, w, s in zip(stamps, wheel, steering, strict=True):
        for m in enc.frames(w, s, t * 1e-9):
            m.channel = "can0"
            msgs.append(m)
    return msgs, (stamps, wheel, steering)


def test_hand_written_candump_log(tmp_path: Path) -> None:
    path = tmp_path / "robot.log"
    path.write_text(CANDUMP)
    got, stats = decode_frames(read_frames(path), CanConfig(), NAMES)
    expected = np.array([1700000000000400000, 1700000000040300000, 1700000000080200000])
    assert np.abs(got.stamps_ns - expected).max() < 1000  # python-can stamps are float s
    wheel = np.array([2**31 - 2, 2**31 + 2, 2**31 + 10]) * TICK
    np.testing.assert_allclose(got.positions[:, 0], wheel, rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.degrees(got.positions[:, 1]), [100.0, -100.0, 0.0], atol=1e-9)
    assert (stats["unknown_id"], stats["wrong_dlc"], stats["wraps"]) == (1, 1, 1)


@pytest.mark.parametrize("suffix", [".log", ".asc", ".blf"])
def test_python_can_log_formats_replay_to_the_same_joints(
    tmp_path: Path, frames: tuple, suffix: str
) -> None:
    msgs, (stamps, wheel, steering) = frames
    path = tmp_path / f"robot{suffix}"
    with can.Logger(path) as logger:
        for m in msgs:
            logger.on_message_received(m)
    got, stats = decode_frames(read_frames(path), CanConfig(), NAMES)
    assert len(got.stamps_ns) == len(stamps) and stats["wraps"] == 1
    rel = (got.stamps_ns - got.stamps_ns[0]) - (stamps - stamps[0])
    assert np.abs(rel).max() < 2000  # the formats keep microseconds or better
    if suffix == ".log":
        assert np.abs(got.stamps_ns - stamps).max() < 2000
    assert np.abs((got.positions[:, 0] - got.positions[0, 0]) - (wheel - wheel[0])).max() < TICK
    assert np.abs(got.positions[:, 1] - steering).max() <= STEER_Q


def test_recorded_raw_frames_re_decode_with_a_corrected_config(
    tmp_path: Path, frames: tuple
) -> None:
    msgs, (stamps, wheel, steering) = frames
    wrong = parse_can_section({"wheel": {"gear_ratio": 10}})  # the robot file was wrong
    stream = JointStream(wrong, load_dbc(wrong), NAMES)
    path = tmp_path / "recorded.mcap"
    with LogWriter(path) as log:
        for m in msgs:
            for out in stream.feed(m):
                log.write(out.topic, out.schema, out.message, out.stamp_ns)
    recorded = read_log(path, joint_names=NAMES, scan_topic=None).joints
    assert np.abs(np.diff(recorded.positions[:, 0]) - 2 * np.diff(wheel)).max() < 2 * TICK
    got, _ = decode_frames(read_frames(path), CanConfig(), NAMES)
    assert np.abs(got.stamps_ns - stamps).max() < 1000
    assert np.abs((got.positions[:, 0] - got.positions[0, 0]) - (wheel - wheel[0])).max() < TICK
    assert np.abs(got.positions[:, 1] - steering).max() <= STEER_Q


def test_replay_onto_a_bus_feeds_the_driver(tmp_path: Path, frames: tuple) -> None:
    msgs, (stamps, _, _) = frames
    path = tmp_path / "robot.log"
    with can.Logger(path) as logger:
        for m in msgs[:100]:
            logger.on_message_received(m)
    config = CanConfig().with_bus(interface="virtual", channel=f"replay-{uuid.uuid4().hex}")
    src = CanJointSource(config, NAMES)
    src.start()
    try:
        deadline = time.monotonic() + 5
        while not src.stats()["connected"] and time.monotonic() < deadline:
            time.sleep(0.01)
        with can.Bus(
            interface="virtual", channel=config.bus["channel"], preserve_timestamps=True
        ) as bus:
            t0 = time.monotonic()
            assert replay(bus, read_frames(path), speed=20.0) == 100
            # paced: 49 gaps of 40 ms at 20x (0.1 s); faster than the recorded 2 s at least
            assert 0.09 < time.monotonic() - t0 < 1.9
        got = []
        while len(got) < 50 and time.monotonic() < deadline:
            got += [m for m in src.read(0.2) if m.topic == "/joint_states"]
    finally:
        src.stop()
    assert [m.stamp_ns for m in got] == pytest.approx(list(stamps[:50]), abs=2000)


def test_unreadable_logs_name_the_file(tmp_path: Path) -> None:
    with pytest.raises(ReplayError, match="no such CAN log"):
        list(read_frames(tmp_path / "none.log"))
    bad = tmp_path / "bad.blf"
    bad.write_bytes(b"not a blf file at all")
    with pytest.raises(ReplayError, match="bad.blf"):
        list(read_frames(bad))


def test_a_frames_topic_of_another_message_type_is_named(tmp_path: Path) -> None:
    path = tmp_path / "poses.mcap"
    with LogWriter(path) as log:
        log.pose_stamped("/can/frames", 1_000_000_000, 0.0, 0.0, 0.0)
    with pytest.raises(ReplayError, match=r"poses.mcap: .*not a can_msgs/msg/Frame"):
        list(read_frames(path))
