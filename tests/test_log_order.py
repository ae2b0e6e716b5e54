"""The log reader's chunk-after-chunk path gives the messages in the MCAP library's
log-time order, and hands a log whose chunks overlap in time to the library."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import breakup_chunk
from mcap.writer import CompressionType

from contract.log import read_log
from contract.mcap_reader import (
    FastDecoderFactory,
    LogError,
    chunk_messages,
    chunks_in_time_order,
    iter_file,
)
from contract.messages import stamp_ns
from contract.writer import LogWriter

TOPICS = ["/joint_states", "/scan"]
# Chunks (closed by flush) of (log time in ms, topic); each message is numbered in the
# order written, the number its joint position or first range.
LAYOUTS = {
    "in order": [[(0, "j"), (0, "s"), (1, "j"), (2, "o")], [(3, "j"), (3, "s"), (4, "j")]],
    "out of order in a chunk": [[(0, "j"), (2, "j"), (1, "s"), (1, "j")], [(5, "j"), (4, "s")]],
    "ties across chunks": [[(0, "j"), (2, "s")], [(2, "j"), (2, "s"), (3, "j")]],
    "overlapping chunks": [[(0, "j"), (5, "s"), (6, "j")], [(1, "j"), (2, "s"), (7, "j")]],
}


SCAN = dict(angle_min=-1.0, angle_increment=0.25, time_increment=0.0, scan_time=0.1,
            range_min=0.0, range_max=100.0)


def _write(
    path: Path,
    chunks: list[list[tuple[int, str]]],
    compression: CompressionType = CompressionType.ZSTD,
) -> None:
    number = 0
    with LogWriter(path, compression=compression) as w:
        for chunk in chunks:
            for ms, topic in chunk:
                stamp = ms * 1_000_000
                if topic == "j":
                    w.joint_state("/joint_states", stamp, ["w"], [float(number)])
                elif topic == "s":
                    w.laser_scan("/scan", stamp, np.full(8, float(number)), **SCAN)
                else:
                    w.pose_stamped("/other", stamp, 0.0, 0.0, 0.0)
                number += 1
            w.flush()


def _number(msg: object) -> int:
    values = msg.position if hasattr(msg, "position") else msg.ranges  # type: ignore[attr-defined]
    return int(values[0])


def _library_order(path: Path) -> list[tuple[str, int, int]]:
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[FastDecoderFactory()])
        return [
            (channel.topic, stamp_ns(msg.header), _number(msg))
            for _, channel, _, msg in reader.iter_decoded_messages(topics=TOPICS)
        ]


@pytest.mark.parametrize("layout", LAYOUTS)
def test_messages_come_in_the_librarys_log_time_order(tmp_path, layout):
    path = tmp_path / "log.mcap"
    _write(path, LAYOUTS[layout])
    ours = [(topic, stamp_ns(msg.header), _number(msg)) for topic, msg in
            iter_file(path, TOPICS, [])]
    expected = _library_order(path)
    assert ours == expected
    assert len(ours) == sum(t != "o" for chunk in LAYOUTS[layout] for _, t in chunk)
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and len(summary.chunk_indexes) == 2
    chunks = chunks_in_time_order(summary, TOPICS)
    assert (chunks is None) == (layout == "overlapping chunks")


def test_a_log_with_overlapping_chunks_loses_nothing(tmp_path):
    path = tmp_path / "log.mcap"
    _write(path, LAYOUTS["overlapping chunks"])
    log = read_log(path, joint_names=("w",))
    assert log.warnings == []  # sorted by log time: no stamp went backwards
    assert log.joints.stamps_ns.tolist() == [0, 1_000_000, 6_000_000, 7_000_000]
    assert log.joints.positions[:, 0].tolist() == [0.0, 3.0, 2.0, 5.0]
    assert log.scans is not None and log.scans.stamps_ns.tolist() == [2_000_000, 5_000_000]


def test_a_chunk_without_message_indexes_goes_to_the_library(tmp_path):
    path = tmp_path / "log.mcap"
    _write(path, LAYOUTS["in order"])
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    summary.chunk_indexes[0].message_index_offsets.clear()
    assert chunks_in_time_order(summary, TOPICS) is None
    summary.chunk_indexes[1].message_index_offsets.clear()
    assert chunks_in_time_order(summary, TOPICS) is None


@pytest.mark.parametrize("damage", ["compressed bytes", "a message's length"])
def test_a_damaged_chunk_in_a_finished_log_is_a_clear_error(tmp_path, damage):
    path = tmp_path / "log.mcap"
    _write(path, LAYOUTS["in order"], CompressionType.ZSTD if damage == "compressed bytes"
           else CompressionType.NONE)
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    second = summary.chunk_indexes[1]
    data = bytearray(path.read_bytes())
    end = second.chunk_start_offset + second.chunk_length
    if damage == "compressed bytes":
        data[end - 20 : end - 12] = b"\xff" * 8
    else:  # the chunk's first record (a message: its channel came in the first chunk)
        # opcode, length, start and end time, size, crc, "" compression, records length
        first = second.chunk_start_offset + 1 + 8 + 8 + 8 + 8 + 4 + 4 + 8
        assert data[first] == 0x05  # opcode MESSAGE
        data[first + 1 : first + 9] = (10**9).to_bytes(8, "little")  # far past the end
    path.write_bytes(bytes(data))
    with pytest.raises(LogError, match=r"log\.mcap: damaged after \d+ messages"):
        read_log(path, joint_names=("w",))


def _chunk(records: bytes) -> Chunk:
    return Chunk(compression="", data=records, message_end_time=0, message_start_time=0,
                 uncompressed_crc=0, uncompressed_size=len(records))


def _message(channel: int, log_time: int, data: bytes) -> bytes:
    body = struct.pack("<HIQQ", channel, 0, log_time, log_time) + data
    return struct.pack("<BQ", 0x05, len(body)) + body


def test_chunk_messages_walks_the_records_as_the_library_does():
    other = struct.pack("<BQ", 0x01, 3) + b"abc"  # not a message: passed over
    records = _message(1, 20, b"first") + other + _message(2, 10, b"") + _message(1, 5, b"x")
    assert chunk_messages(_chunk(records), {1, 2}) == [
        (20, 1, b"first"), (10, 2, b""), (5, 1, b"x"),
    ]
    assert chunk_messages(_chunk(records), {2}) == [(10, 2, b"")]
    library = [(m.log_time, m.channel_id, m.data) for m in breakup_chunk(_chunk(records))
               if isinstance(m, Message)]
    assert chunk_messages(_chunk(records), {1, 2}) == library


@pytest.mark.parametrize(("records", "said"), [
    (_message(1, 5, b"abc")[:-1], r"length \(25 bytes at byte 9\) runs past its chunk's end"),
    (_message(1, 5, b"") + b"\x05\x00", r"record header at byte 31 runs past"),
    (struct.pack("<BQ", 0x05, 4) + b"\x01\x00\x00\x00", r"message record of 4 bytes, shorter"),
])
def test_chunk_messages_names_a_record_that_does_not_fit(records, said):
    with pytest.raises(McapError, match=said):
        chunk_messages(_chunk(records), {1})
