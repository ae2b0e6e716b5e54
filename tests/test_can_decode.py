"""Decoding without a bus: counter wraps, freshness policy, bad frames, encoder round trip."""

from __future__ import annotations

import logging
import math
from pathlib import Path

import can
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers.can.config import REFERENCE_DBC, CanConfig, load_dbc, parse_can_section
from drivers.can.decoder import FrameDecoder
from drivers.can.fake import JointFrameEncoder, joint_arrays
from drivers.can.joints import JointStream
from drivers.can.pairing import Pairing
from drivers.can.replay import decode_frames
from drivers.unwrap import CounterUnwrapper

NAMES = ("front_wheel", "steering")
TICK = 2 * math.pi / 163840
STEER_Q = math.radians(0.01) / 2 + 1e-12  # half a 0.01 deg step


def _wrap(value: int, bits: int, signed: bool) -> int:
    value %= 1 << bits
    if signed and value >= 1 << (bits - 1):
        value -= 1 << bits
    return value


@pytest.mark.parametrize(("bits", "signed"), [(32, True), (32, False), (16, False), (16, True)])
@settings(max_examples=60, deadline=None)
@given(data=st.data())
def test_unwrap_follows_any_walk_slower_than_half_the_range(
    bits: int, signed: bool, data: st.DataObject
) -> None:
    half = 1 << (bits - 1)
    start = data.draw(st.integers(-(1 << 40), 1 << 40))
    steps = data.draw(st.lists(st.integers(-half + 1, half - 1), min_size=1, max_size=50))
    u = CounterUnwrapper(bits)
    true = start
    first = u.update(_wrap(true, bits, signed))
    for step in steps:
        true += step
        assert u.update(_wrap(true, bits, signed)) - first == true - start


def test_unwrap_counts_wraps() -> None:
    u = CounterUnwrapper(16)
    for raw in (65000, 65500, 200, 900, 65300):
        u.update(raw)
    assert u.total == 65300  # forward over the end, then back over it
    assert u.wraps == 2


def test_pair_policy_pairs_fresh_readings_within_skew() -> None:
    p = Pairing("pair", max_skew=0.02, max_age=0.2)
    assert p.offer("wheel", 1.0, 0) is None
    assert p.offer("steering", 0.5, 1_000_000) == (1_000_000, 1.0, 0.5)
    assert p.offer("steering", 0.6, 40_000_000) is None  # wheel reading already used
    assert p.offer("wheel", 2.0, 41_000_000) == (41_000_000, 2.0, 0.6)
    assert p.offer("wheel", 3.0, 80_000_000) is None
    assert p.offer("wheel", 4.0, 120_000_000) is None  # 3.0 never paired
    assert p.counts["unpaired"] == 1
    assert p.offer("steering", 0.7, 160_000_000) is None  # 40 ms apart: beyond max_skew
    assert p.counts["samples"] == 2


def test_stale_joint_is_flagged_not_invented(caplog: pytest.LogCaptureFixture) -> None:
    p = Pairing("wheel", max_skew=0.02, max_age=0.1)
    assert p.offer("steering", 0.1, 0) is None  # steering does not trigger this policy
    assert p.offer("wheel", 1.0, 10_000_000) == (10_000_000, 1.0, 0.1)
    with caplog.at_level(logging.WARNING):
        for k in range(2, 10):
            assert p.offer("wheel", float(k), k * 40_000_000) in (None, (k * 40_000_000, k, 0.1))
    assert p.stale == {"wheel": False, "steering": True}
    assert p.counts["stale_episodes"] == 1 and p.counts["stale_drops"] == 7
    assert sum("steering data is stale" in r.message for r in caplog.records) == 1
    assert p.offer("steering", 0.2, 400_000_000) is None
    assert not p.stale["steering"]
    assert p.offer("wheel", 11.0, 401_000_000) == (401_000_000, 11.0, 0.2)


def test_a_joint_not_yet_seen_is_stale_only_after_max_age() -> None:
    p = Pairing("pair", max_skew=0.02, max_age=0.1)
    p.offer("wheel", 1.0, 0)
    assert not p.stale["steering"]
    p.offer("wheel", 2.0, 150_000_000)
    assert p.stale["steering"]


def _frame(can_id: int, data: bytes, **kw: object) -> can.Message:
    return can.Message(arbitration_id=can_id, is_extended_id=False, data=data, **kw)


def test_bad_frames_are_counted_and_logged_once(caplog: pytest.LogCaptureFixture) -> None:
    config = CanConfig()
    dec = FrameDecoder(config, load_dbc(config))
    with caplog.at_level(logging.WARNING):
        for _ in range(3):
            assert dec.decode(_frame(0x181, b"\x01\x02\x03")) == []  # 3 bytes, needs 8
            assert dec.decode(_frame(0x123, b"\x00")) == []
        assert (
            dec.decode(can.Message(arbitration_id=0x181, is_extended_id=True, data=bytes(8))) == []
        )
        assert dec.decode(_frame(0x182, b"\x10\x00\x01\x00")) == []  # status 1: not ok
        assert dec.decode(_frame(0x181, b"", is_remote_frame=True, dlc=8)) == []
        ok = dec.decode(_frame(0x182, b"\x10\x27\x00\x00"))  # 100.00 deg, status ok
    assert [r.role for r in ok] == ["steering"]
    assert ok[0].value == pytest.approx(math.radians(100.0))
    c = dec.counts
    assert (c["wrong_dlc"], c["unknown_id"], c["status_fault"], c["rtr"]) == (3, 4, 1, 1)
    assert c["frames"] == 10 and c["readings"] == 1
    assert sum("the DBC expects 8" in r.message for r in caplog.records) == 1


def test_error_frames_and_bus_off_are_reported(caplog: pytest.LogCaptureFixture) -> None:
    config = CanConfig()
    dec = FrameDecoder(config, load_dbc(config))
    err = can.Message(arbitration_id=0x40, is_error_frame=True, is_extended_id=True, data=bytes(8))
    with caplog.at_level(logging.ERROR):
        dec.decode(err)
        dec.decode(err)
    assert dec.bus_off and dec.counts["error_frames"] == 2 and dec.counts["bus_off"] == 2
    assert sum("bus-off" in r.message for r in caplog.records) == 1
    dec.decode(_frame(0x182, b"\x00\x00\x00\x00"))
    assert not dec.bus_off


FRAME = st.builds(
    lambda can_id, ext, data, rtr, err, dlc_shift: can.Message(
        arbitration_id=can_id if ext else can_id & 0x7FF,
        is_extended_id=ext,
        data=b"" if rtr else data,
        dlc=max(0, len(data) + dlc_shift) if not rtr else len(data),
        is_remote_frame=rtr,
        is_error_frame=err,
        timestamp=1.0,
        check=False,
    ),
    can_id=st.one_of(st.sampled_from([0x181, 0x182, 0x40]), st.integers(0, 0x1FFFFFFF)),
    ext=st.booleans(),
    data=st.binary(min_size=0, max_size=64),
    rtr=st.booleans(),
    err=st.booleans(),
    dlc_shift=st.sampled_from([0, 0, 0, 1, -1, 7]),
)


@settings(max_examples=300, deadline=None)
@given(frames=st.lists(FRAME, max_size=40))
def test_fuzzed_frames_never_raise_and_every_frame_is_counted(frames: list[can.Message]) -> None:
    config = CanConfig()
    stream = JointStream(config, load_dbc(config), NAMES)
    frame_msgs = 0
    for msg in frames:
        out = stream.feed(msg)
        frame_msgs += sum(o.topic == "/can/frames" for o in out)
        for o in out:
            if o.topic == "/joint_states":
                assert all(math.isfinite(p) for p in o.message["position"])
    s = stream.stats()
    assert frame_msgs == s["frames"] == len(frames)
    accounted = (
        s["error_frames"]
        + s["unknown_id"]
        + s["rtr"]
        + s["wrong_dlc"]
        + s["undecodable"]
        + s["status_fault"]
        + s["readings"]
    )
    assert accounted == len(frames)


def _variant_dbc(tmp_path: Path, signal: str) -> Path:
    text = REFERENCE_DBC.read_text().replace(
        "SG_ PositionActual : 0|32@1- (1,0) [-2147483648|2147483647]", signal
    )
    path = tmp_path / "variant.dbc"
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def sample(sample_tricycle: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return joint_arrays(sample_tricycle)


@pytest.mark.parametrize(
    ("signal", "extra", "start"),
    [
        (None, {}, 2**31 - 5_000_000),  # int32 wraps to negative
        ("SG_ PositionActual : 0|32@1+ (1,0) [0|4294967295]", {}, 2**32 - 3_000_000),  # uint32
        ("SG_ PositionActual : 0|16@1+ (1,0) [0|65535]", {}, 0),  # cheap 16-bit encoder
        (None, {"counter_bits": 16}, 0),  # 16-bit counter in the 32-bit field
    ],
)
def test_encoder_round_trip_equals_the_log_within_quantisation(
    tmp_path: Path, sample: tuple, signal: str | None, extra: dict, start: int
) -> None:
    table: dict = {"wheel": extra}
    if signal is not None:
        table["dbc"] = str(_variant_dbc(tmp_path, signal))
    config = parse_can_section(table)
    db = load_dbc(config)
    stamps, wheel, steering = sample
    enc = JointFrameEncoder(config, db, counter_start=start)
    frames = [
        m
        for t, w, s in zip(stamps, wheel, steering, strict=True)
        for m in enc.frames(w, s, t * 1e-9)
    ]
    got, stats = decode_frames(frames, config, NAMES, db)
    assert stats["wraps"] >= 1
    assert len(got.stamps_ns) == len(stamps)
    assert np.abs(got.stamps_ns - stamps).max() < 1000  # float seconds on the bus: < 1 us
    rel = got.positions[:, 0] - got.positions[0, 0]
    assert np.abs(rel - (wheel - wheel[0])).max() < TICK
    assert np.abs(got.positions[:, 1] - steering).max() <= STEER_Q


def test_counter_start_zero_reproduces_absolute_wheel_angle(sample: tuple) -> None:
    config = CanConfig()
    stamps, wheel, steering = sample
    enc = JointFrameEncoder(config, load_dbc(config))
    frames = [
        m
        for t, w, s in zip(stamps[:50], wheel[:50], steering[:50], strict=True)
        for m in enc.frames(w, s, t * 1e-9)
    ]
    got, _ = decode_frames(frames, config, NAMES)
    assert np.abs(got.positions[:, 0] - wheel[:50]).max() < TICK / 2



def test_pair_policy_with_three_joints_waits_for_all_of_them() -> None:
    p = Pairing("pair", max_skew=0.02, max_age=0.2, roles=("a", "b", "c"))
    assert p.offer("a", 1.0, 0) is None
    assert p.offer("c", 3.0, 5_000_000) is None
    assert p.offer("b", 2.0, 10_000_000) == (10_000_000, 1.0, 2.0, 3.0)
    assert p.offer("a", 1.5, 40_000_000) is None and p.offer("b", 2.5, 41_000_000) is None
    assert p.offer("c", 3.5, 70_000_000) is None  # 30 ms from a: beyond max_skew
    p2 = Pairing("b", max_skew=0.02, max_age=0.2, roles=("a", "b", "c"))
    assert p2.offer("a", 1.0, 0) is None and p2.offer("b", 2.0, 1) is None  # c never seen
    assert p2.counts["stale_drops"] == 1
    assert p2.offer("c", 3.0, 2) is None and p2.offer("b", 2.1, 3) == (3, 1.0, 2.1, 3.0)


def test_unwrap_peek_does_not_take_the_reading() -> None:
    u = CounterUnwrapper(32)
    assert u.peek(7) == 7 and u.total is None
    u.update(2**32 - 10)
    assert u.peek(5) == 2**32 + 5 and u.peek(2**32 - 20) == 2**32 - 20
    assert u.total == 2**32 - 10 and u.wraps == 0
