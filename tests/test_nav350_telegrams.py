"""Telegram building and parsing in both framings, and the mNPOSGetData answer round trip."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from drivers.nav350.telegrams import (
    PoseData,
    TelegramError,
    build_sfa,
    build_values,
    parse,
    read_pose_data,
    write_pose_data,
)
from tests.nav350_samples import pose_data


def assert_same(a: PoseData, b: PoseData) -> None:
    assert (a.version, a.error_code, a.wait, a.mask) == (b.version, b.error_code, b.wait, b.mask)
    assert a.pose == b.pose and a.reflector_filter == b.reflector_filter
    assert a.reflectors == b.reflectors
    for ca, cb in zip(a.channels + [a.remission], b.channels + [b.remission], strict=True):
        assert (ca.name, ca.start_angle_mdeg, ca.angle_res_mdeg, ca.timestamp_ms) == (
            cb.name,
            cb.start_angle_mdeg,
            cb.angle_res_mdeg,
            cb.timestamp_ms,
        )
        np.testing.assert_array_equal(ca.values, cb.values)


@pytest.mark.parametrize("framing", ["cola-a", "cola-b"])
def test_pose_data_round_trip(framing):
    data = pose_data()
    back = read_pose_data(parse(write_pose_data(framing, data), framing))
    assert_same(data, back)


@pytest.mark.parametrize("framing", ["cola-a", "cola-b"])
def test_absent_blocks_still_send_their_flags(framing):
    payload = write_pose_data(framing, PoseData(error_code=1))
    if framing == "cola-a":
        assert payload == b"sAN mNPOSGetData 1 1 1 2 0 0 0 0"
    back = read_pose_data(parse(payload, framing))
    assert back.error_code == 1 and back.pose is None and not back.channels


def test_cola_a_signed_values_are_twos_complement_hex():
    payload = write_pose_data("cola-a", pose_data())
    tokens = payload.split(b" ")
    assert tokens[7] == b"FFFFFC18"  # pose x = -1000 mm
    assert tokens[9] == b"57E3F"  # phi 359999 mdeg, upper-case hex, no prefix


def test_start_up_requests_in_both_framings():
    assert build_values("cola-a", "sMN", "SetAccessMode", 3, 0xF4724744) == (
        b"sMN SetAccessMode 3 F4724744"
    )
    assert build_values("cola-b", "sMN", "SetAccessMode", 3, 0xF4724744) == (
        b"sMN SetAccessMode \x03\xf4\x72\x47\x44"
    )
    assert build_values("cola-a", "sWN", "NLMDLandmarkDataFormat", 0, 1, 1) == (
        b"sWN NLMDLandmarkDataFormat 0 1 1"
    )
    assert build_values("cola-b", "sWA", "NEVACurrLayer") == b"sWA NEVACurrLayer"


def test_requests_may_send_signed_decimal():
    tel = parse(b"sMN mNEVAChangeState +4", "cola-a")
    assert tel.values() == (4,)
    with pytest.raises(TelegramError, match="out of range"):
        parse(b"sMN mNEVAChangeState -4", "cola-a").values()


@pytest.mark.parametrize("framing", ["cola-a", "cola-b"])
def test_sfa_carries_its_code(framing):
    tel = parse(build_sfa(framing, 0x11), framing)
    assert tel.kind == "sFA" and tel.sfa_code == 0x11


@pytest.mark.parametrize(
    ("payload", "message"),
    [
        (b"sAN mNPOSGetData 1 0 1 2 0 0 0", "ends before rssiValid"),
        (b"sAN mNPOSGetData 1 0 1 2 2 0 0 0", "poseValid must be 0 or 1"),
        (b"sAN mNPOSGetData 1 0 1 2 0 0 0 0 5", "trailing"),
        (b"sAN mNPOSGetData 1 0 1 2 0 0 1 DIST2", "DIST2"),
        (b"sAN mNPOSGetData 1 0 1 G 0 0 0 0", "mask: 'G' is not a number"),
        (b"xAN mNPOSGetData", "unknown command type"),
        (b"sAN  mNPOSGetData", "empty token"),
        (b"sAN mNPOSGetData 1 0 1 2 1 0 0 57E41", "360000"),
    ],
)
def test_parse_errors_name_the_field(payload, message):
    with pytest.raises(TelegramError, match=message):
        read_pose_data(parse(payload, "cola-a"))


def test_binary_answer_cut_short_names_the_field():
    payload = write_pose_data("cola-b", pose_data())
    with pytest.raises(TelegramError, match="DIST1 values"):
        read_pose_data(parse(payload[:200], "cola-b"))


SHORT = b"sAN mNPOSGetData 1 0 1 2 0 0 1 DIST1 %s %s 0 FA 64 2 3E8 7D0 0"


@pytest.mark.parametrize(
    ("scale", "offset", "want"),
    [
        (b"3F800000", b"00000000", (1.0, 0.0)),
        (b"3F800000", b"0", (1.0, 0.0)),  # the usual short zero
        (b"3F8", b"0", (struct.unpack(">f", bytes.fromhex("000003F8"))[0], 0.0)),
        (b"40000000", b"BF800000", (2.0, -1.0)),
    ],
)
def test_cola_a_floats_of_one_to_eight_hex_digits_are_bit_patterns(scale, offset, want):
    """As SICK's drivers (strtoul): the hex digits are the IEEE bits, however few."""
    data = read_pose_data(parse(SHORT % (scale, offset), "cola-a"))
    ch = data.channel("DIST1")
    assert ch is not None and (ch.scale, ch.offset) == want
    assert ch.values.tolist() == [1000, 2000] and ch.timestamp_ms == 100


@pytest.mark.parametrize("scale", [b"13F800000", b"3F80000G", b"+1"])
def test_cola_a_float_of_more_than_eight_digits_or_not_hex_is_refused(scale):
    with pytest.raises(TelegramError, match="DIST1 scaleFactor"):
        read_pose_data(parse(SHORT % (scale, b"0"), "cola-a"))


@pytest.mark.parametrize(
    ("scale", "offset"),
    [
        (b"BF800000", b"0"),  # -1.0: negative ranges
        (b"7F7FFFFF", b"0"),  # 3.4e38: overflows float32 ranges
        (b"0", b"0"),  # 0.0
        (b"7FC00000", b"0"),  # NaN
        (b"3F800000", b"7F800000"),  # offset inf
        (b"3F800000", b"5F000000"),  # offset 9.2e18
    ],
)
def test_a_scale_or_offset_no_laser_sends_is_refused(scale, offset):
    with pytest.raises(TelegramError, match=r"DIST1: scale .* unusable \(the scale must be in"):
        read_pose_data(parse(SHORT % (scale, offset), "cola-a"))
