"""CoLa-A / CoLa-B framing: the documented example, split and merged reads, garbage, bad frames."""

from __future__ import annotations

import pytest

from drivers.nav350.cola import (
    ColaAFramer,
    ColaBFramer,
    encode_cola_a,
    encode_cola_b,
    make_framer,
    xor_checksum,
)


def test_cola_b_matches_the_documented_example():
    payload = b"sMN mNPOSGetData \x01\x02"
    frame = encode_cola_b(payload)
    assert frame == bytes.fromhex("0202020200000013") + payload + bytes.fromhex("7A")
    assert xor_checksum(payload) == 0x7A


@pytest.mark.parametrize("framing", ["cola-a", "cola-b"])
def test_frames_split_byte_by_byte_and_merged_in_one_read(framing):
    payloads = [b"sAN SetAccessMode 1", b"sWA NEVACurrLayer", b"sMA mNPOSGetData"]
    framer = make_framer(framing)
    stream = b"".join(framer.encode(p) for p in payloads)
    got = []
    for i in range(len(stream)):
        got += framer.feed(stream[i : i + 1])
    assert got == payloads
    assert make_framer(framing).feed(stream) == payloads
    assert framer.stats.frames == 3 and framer.stats.garbage_bytes == 0


def test_cola_a_garbage_between_frames_is_counted_and_skipped():
    f = ColaAFramer()
    data = b"noise\x03\x03" + encode_cola_a(b"sWA A") + b"xyz" + encode_cola_a(b"sWA B")
    assert f.feed(data) == [b"sWA A", b"sWA B"]
    assert f.stats.garbage_bytes == 7 + 3


def test_cola_a_frame_cut_by_a_new_stx_is_dropped_and_the_next_kept():
    f = ColaAFramer()
    assert f.feed(b"\x02sAN half" + encode_cola_a(b"sWA B")) == [b"sWA B"]
    assert f.stats.truncated == 1


def test_cola_a_oversized_frame_is_dropped_whole_then_resync():
    f = ColaAFramer(max_frame=100)
    big = b"\x02" + b"A" * 150
    assert f.feed(big) == []
    assert f.feed(b"B" * 50 + b"\x03" + encode_cola_a(b"sWA ok")) == [b"sWA ok"]
    assert f.stats.oversized == 1 and f.stats.frames == 1


def test_cola_b_bad_checksum_resyncs_on_the_next_frame():
    f = ColaBFramer()
    bad = bytearray(encode_cola_b(b"sAN x 1"))
    bad[-1] ^= 0xFF
    assert f.feed(bytes(bad) + encode_cola_b(b"sWA ok")) == [b"sWA ok"]
    assert f.stats.bad_checksum == 1


def test_cola_b_oversized_frame_is_skipped_by_its_length():
    f = ColaBFramer(max_frame=100)
    big = encode_cola_b(b"sAN y " + b"\x02\x02\x02\x02" * 100)
    good = encode_cola_b(b"sWA ok")
    got = []
    for i in range(0, len(big + good), 7):
        got += f.feed((big + good)[i : i + 7])
    assert got == [b"sWA ok"]
    assert f.stats.oversized == 1


def test_cola_b_magic_split_across_reads_is_not_lost():
    f = ColaBFramer()
    frame = encode_cola_b(b"sWA ok")
    assert f.feed(b"junk" + frame[:2]) == []
    assert f.feed(frame[2:]) == [b"sWA ok"]
    assert f.stats.garbage_bytes == 4


def test_cola_a_payload_with_stx_cannot_be_encoded():
    with pytest.raises(ValueError, match="STX"):
        encode_cola_a(b"a\x02b")
    with pytest.raises(ValueError, match="framing"):
        make_framer("cola-c")
