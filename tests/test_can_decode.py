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
from drivers.can.replay import decode_frames, read_frames, replay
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


@pytest.mark.parametrize("stamp", [math.nan, math.inf, -math.inf, -1.0, 1e300])
def test_a_frame_stamped_with_no_time_a_log_can_hold_is_dropped_and_counted(
    stamp: float, caplog: pytest.LogCaptureFixture
) -> None:
    config = CanConfig()
    stream = JointStream(config, load_dbc(config), NAMES)
    with caplog.at_level(logging.WARNING):
        for can_id in (0x182, 0x555):  # a known steering frame, an unknown identifier
            assert stream.feed(_frame(can_id, b"\x10\x27\x00\x00", timestamp=stamp)) == []
        good = stream.feed(_frame(0x182, b"\x10\x27\x00\x00", timestamp=2.0))
    assert [o.topic for o in good] == ["/can/frames"]  # recorded; no wheel yet to pair with
    s = stream.stats()
    assert (s["frames"], s["bad_stamp"], s["unknown_id"], s["readings"]) == (3, 2, 0, 1)
    assert any("dropped" in r.message and "0x182" in r.message for r in caplog.records)


def test_a_candump_log_with_a_non_finite_stamp_decodes_the_rest(tmp_path: Path) -> None:
    log = tmp_path / "inf.log"
    log.write_text("(inf) can0 182#10270000\n(nan) can0 181#0000000000000000\n"
                   "(1700000000.000000) can0 182#10270000\n")
    samples, counts = decode_frames(read_frames(log), CanConfig(), NAMES)
    assert counts["bad_stamp"] == 2 and counts["readings"] == 1
    assert len(samples.stamps_ns) == 0  # one steering reading and no wheel: nothing paired


def test_replay_skips_frames_it_cannot_pace() -> None:
    class Collect:
        def __init__(self) -> None:
            self.sent: list[can.Message] = []

        def send(self, msg: can.Message) -> None:
            self.sent.append(msg)

    bus = Collect()
    frames = [_frame(0x182, bytes(4), timestamp=t) for t in (1.0, math.inf, math.nan, 1.001)]
    assert replay(bus, frames, speed=math.inf) == 2  # type: ignore[arg-type]
    assert [m.timestamp for m in bus.sent] == [1.0, 1.001]


MUX_DBC = """VERSION ""

NS_ :

BS_:

BU_: Agent Drive Steer

BO_ 385 DriveMux: 8 Drive
 SG_ Mux M : 0|8@1+ (1,0) [0|255] "" Agent
 SG_ Count m1 : 8|32@1- (1,0) [-2147483648|2147483647] "inc" Agent
 SG_ Other m2 : 8|16@1+ (1,0) [0|65535] "" Agent

BO_ 386 SteerMux: 4 Steer
 SG_ Mux M : 0|8@1+ (1,0) [0|255] "" Agent
 SG_ Angle m1 : 8|16@1- (0.01,0) [-327.68|327.67] "deg" Agent
 SG_ Status m1 : 24|8@1+ (1,0) [0|255] "" Agent
"""


def test_a_multiplexed_frame_without_the_joints_signals_is_counted_not_raised(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    dbc = tmp_path / "mux.dbc"
    dbc.write_text(MUX_DBC)
    config = parse_can_section({
        "dbc": str(dbc),
        "wheel": {"message": "DriveMux", "signal": "Count"},
        "steering": {"message": "SteerMux", "signal": "Angle", "status_signal": "Status",
                     "unit": "deg"},
    })
    dec = FrameDecoder(config, load_dbc(config))
    with caplog.at_level(logging.WARNING):
        assert dec.decode(_frame(0x181, b"\x02" + bytes(7))) == []  # selector 2: no Count
        assert dec.decode(_frame(0x182, b"\x02" + bytes(3))) == []  # no Angle, no Status
        wheel = dec.decode(_frame(0x181, b"\x01" + (5).to_bytes(4, "little") + bytes(3)))
        steer = dec.decode(_frame(0x182, b"\x01" + (1000).to_bytes(2, "little") + b"\x00"))
    assert dec.counts["undecodable"] == 2
    assert [r.role for r in wheel] == ["wheel"] and [r.role for r in steer] == ["steering"]
    assert steer[0].value == pytest.approx(math.radians(10.0))
    assert any("multiplexed out" in r.message and "Count" in r.message for r in caplog.records)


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
    lambda can_id, ext, data, rtr, err, dlc_shift, stamp: can.Message(
        arbitration_id=can_id if ext else can_id & 0x7FF,
        is_extended_id=ext,
        data=b"" if rtr else data,
        dlc=max(0, len(data) + dlc_shift) if not rtr else len(data),
        is_remote_frame=rtr,
        is_error_frame=err,
        timestamp=stamp,
        check=False,
    ),
    can_id=st.one_of(st.sampled_from([0x181, 0x182, 0x40]), st.integers(0, 0x1FFFFFFF)),
    ext=st.booleans(),
    data=st.binary(min_size=0, max_size=64),
    rtr=st.booleans(),
    err=st.booleans(),
    dlc_shift=st.sampled_from([0, 0, 0, 1, -1, 7]),
    stamp=st.sampled_from([1.0, 1.0, 1.0, 1.0, math.nan, math.inf, -1.0, 1e300]),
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
    assert s["frames"] == len(frames)
    assert frame_msgs == len(frames) - s["bad_stamp"]  # no time a log can hold: not recorded
    accounted = (
        s["bad_stamp"]
        + s["error_frames"]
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
