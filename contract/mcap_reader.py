"""Decoded messages out of MCAP logs: one file, several, or a ROS 2 bag directory.

A file whose writer died before finishing (no valid footer) is salvaged: every complete
chunk is read in file order and a warning says how much was recovered. Every chunk's CRC
is checked, so flipped bits are an error, not silently wrong data. Errors are
``LogError``s that say in words what is wrong with which file: whatever the MCAP library,
a decompressor or a message definition's parser raises on a damaged file is one.
"""

from __future__ import annotations

import os
import struct
from collections.abc import Callable, Container, Iterable, Iterator
from dataclasses import dataclass
from io import BytesIO
from pathlib import Path
from types import SimpleNamespace
from typing import Any, BinaryIO

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.decoder import DecoderFactory as _Factory
from mcap.exceptions import DecoderNotFoundError, McapError
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, ChunkIndex, Message, Schema
from mcap.stream_reader import StreamReader, get_chunk_data_stream
from mcap.summary import Summary
from mcap_ros2.decoder import DecoderFactory

MAGIC = b"\x89MCAP0\r\n"
# A chunk claiming more than this uncompressed is damage (writers make chunks of about 1 MiB).
MAX_CHUNK_BYTES = 1 << 30


class LogError(ValueError):
    """A log that cannot be used as asked: the message names file, topic or field."""


_STAMP = struct.Struct("<iiI")  # sec, nanosec, frame_id length (after the CDR header)
_SCAN_FIELDS = struct.Struct("<7f")
_SCAN_NAMES = (
    "angle_min", "angle_max", "angle_increment", "time_increment", "scan_time",
    "range_min", "range_max",
)


def _align4(offset: int) -> int:
    return (offset + 3) & ~3


def decode_laser_scan(data: bytes) -> SimpleNamespace | None:
    """A little-endian CDR ``sensor_msgs/msg/LaserScan``, its ranges and intensities as
    float32 arrays (no per-float Python objects); None when the bytes do not lay out as
    one exactly (the generic decoder then takes it)."""
    if len(data) < 16 or data[1] != 1:  # CDR_LE encapsulation
        return None
    body = memoryview(data)[4:]
    sec, nanosec, n = _STAMP.unpack_from(body, 0)
    pos = 12 + n
    if n < 1 or pos > len(body):
        return None
    frame_id = bytes(body[12 : pos - 1]).decode("utf-8", errors="replace")
    pos = _align4(pos)
    if pos + 32 > len(body):
        return None
    fields = dict(zip(_SCAN_NAMES, _SCAN_FIELDS.unpack_from(body, pos), strict=True))
    pos += 28
    arrays = []
    for _ in range(2):  # ranges, intensities
        pos = _align4(pos)
        if pos + 4 > len(body):
            return None
        (count,) = struct.unpack_from("<I", body, pos)
        pos += 4
        if pos + 4 * count > len(body):
            return None
        arrays.append(np.frombuffer(body, dtype="<f4", count=count, offset=pos))
        pos += 4 * count
    if len(body) - pos > 3:  # only padding may follow
        return None
    stamp = SimpleNamespace(sec=sec, nanosec=nanosec)
    return SimpleNamespace(
        header=SimpleNamespace(stamp=stamp, frame_id=frame_id),
        **fields,
        ranges=arrays[0],
        intensities=arrays[1],
    )


@dataclass(frozen=True)
class _JointLayout:
    """Where a JointState's parts lie in its bytes (offsets into the whole message)."""

    size: int
    frame_id: str
    names: tuple[str, ...]
    head_end: int  # data[12:head_end]: frame_id, names and the position count, as bytes
    head: bytes
    arrays: tuple[tuple[int, int], ...]  # (offset, count) of position, velocity, effort
    counts: tuple[tuple[int, bytes], ...]  # offset and bytes of the velocity, effort counts


def joint_layout(data: bytes) -> _JointLayout | None:
    """The layout of a little-endian CDR ``sensor_msgs/msg/JointState`` (names, then
    position, velocity and effort as float64 arrays); None when the bytes do not lay out as
    one exactly."""
    if len(data) < 16 or data[1] != 1:
        return None
    body = memoryview(data)[4:]
    size = len(body)
    n = _STAMP.unpack_from(body, 0)[2]
    pos = 12 + n
    if n < 1 or pos > size:
        return None
    frame_id = bytes(body[12 : pos - 1]).decode("utf-8", errors="replace")
    pos = _align4(pos)
    if pos + 4 > size:
        return None
    (count,) = struct.unpack_from("<I", body, pos)
    pos += 4
    names = []
    for _ in range(count):
        pos = _align4(pos)
        if pos + 4 > size:
            return None
        (n,) = struct.unpack_from("<I", body, pos)
        if n < 1 or pos + 4 + n > size:
            return None
        names.append(bytes(body[pos + 4 : pos + 3 + n]).decode("utf-8", errors="replace"))
        pos += 4 + n
    arrays, count_at = [], []
    for _ in range(3):  # position, velocity, effort
        pos = _align4(pos)
        if pos + 4 > size:
            return None
        count_at.append(pos + 4)
        (count,) = struct.unpack_from("<I", body, pos)
        pos += 4
        if count:
            pos = (pos + 7) & ~7
        if pos + 8 * count > size:
            return None
        arrays.append((pos + 4, count))
        pos += 8 * count
    if size - pos > 7:
        return None
    head_end = count_at[0] + 4
    return _JointLayout(
        len(data), frame_id, tuple(names), head_end, bytes(data[12:head_end]), tuple(arrays),
        tuple((at, bytes(data[at : at + 4])) for at in count_at[1:]),
    )


def _joint_message(data: bytes, layout: _JointLayout) -> SimpleNamespace:
    sec, nanosec = struct.unpack_from("<iI", data, 4)
    position, velocity, effort = (
        np.frombuffer(data, dtype="<f8", count=count, offset=offset)
        for offset, count in layout.arrays
    )
    stamp = SimpleNamespace(sec=sec, nanosec=nanosec)
    return SimpleNamespace(
        header=SimpleNamespace(stamp=stamp, frame_id=layout.frame_id),
        name=list(layout.names),
        position=position,
        velocity=velocity,
        effort=effort,
    )


def decode_joint_state(data: bytes) -> SimpleNamespace | None:
    """A little-endian CDR ``sensor_msgs/msg/JointState`` (names, then position, velocity
    and effort as float64 arrays); None when the bytes do not lay out as one exactly."""
    layout = joint_layout(data)
    return _joint_message(data, layout) if layout is not None else None


class JointStateDecoder:
    """:func:`decode_joint_state` that keeps the last message's layout: a topic's messages
    share their names and lengths, so the next one's bytes are compared with the kept
    head (names and counts) and its arrays read at the kept offsets, 2-3x faster; bytes
    laid out otherwise are parsed in full."""

    def __init__(self) -> None:
        self._kept: _JointLayout | None = None

    def __call__(self, data: bytes) -> SimpleNamespace | None:
        kept = self._kept
        if (
            kept is not None
            and len(data) == kept.size
            and data[1] == 1
            and data[12 : kept.head_end] == kept.head
            and all(data[at : at + 4] == count for at, count in kept.counts)
        ):
            return _joint_message(data, kept)
        layout = joint_layout(data)
        if layout is None:
            return None
        self._kept = layout
        return _joint_message(data, layout)


_FAST: dict[str, Callable[[], Callable[[bytes], SimpleNamespace | None]]] = {
    "sensor_msgs/msg/LaserScan": lambda: decode_laser_scan,
    "sensor_msgs/msg/JointState": JointStateDecoder,
}


class FastDecoderFactory(_Factory):
    """LaserScan (1,440 floats a message) and JointState decoded with NumPy and struct,
    5-20x faster than the generic CDR decoder; any other type, or bytes laid out
    otherwise, go to the generic one."""

    def __init__(self) -> None:
        self._generic = DecoderFactory()

    def decoder_for(
        self, message_encoding: str, schema: Schema | None
    ) -> Callable[[bytes], Any] | None:
        generic = self._generic.decoder_for(message_encoding, schema)
        make_fast = _FAST.get(schema.name) if schema is not None else None
        if generic is None or make_fast is None:
            return generic
        fast = make_fast()

        def decode(data: bytes) -> Any:
            msg = fast(data)
            return msg if msg is not None else generic(data)

        return decode


def log_files(path: str | Path) -> list[Path]:
    """The MCAP files of a log: the file itself, or a ROS 2 bag directory's split files."""
    path = Path(path)
    if path.is_dir():
        if not (path / "metadata.yaml").is_file():
            raise LogError(
                f"{path}: is a directory but not a ROS 2 bag (no metadata.yaml); "
                "give an .mcap file or a bag directory"
            )
        files = sorted(path.glob("*.mcap"), key=_split_index)
        if not files:
            raise LogError(f"{path}: ROS 2 bag directory without .mcap files")
        return files
    if not path.exists():
        raise LogError(f"{path}: no such file")
    return [path]


def _split_index(path: Path) -> tuple[int, str]:
    """rosbag2 names split files ``<bag>_<N>.mcap``: order by N, then by name."""
    tail = path.stem.rsplit("_", 1)[-1]
    return (int(tail) if tail.isdigit() else -1, path.name)


def _check_header(path: Path) -> None:
    """A clear error for files that are not MCAP at all (empty, too short, other magic)."""
    try:
        with open(path, "rb") as f:
            head = f.read(len(MAGIC) + 1)
    except IsADirectoryError:
        raise LogError(f"{path}: is a directory, not an MCAP file") from None
    except OSError as exc:
        raise LogError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    if not head:
        raise LogError(f"{path}: the file is empty, not an MCAP log")
    if not head.startswith(MAGIC[: len(head)]) or len(head) < len(MAGIC):
        raise LogError(f"{path}: not an MCAP file (it does not start with the MCAP magic)")
    if len(head) == len(MAGIC):
        raise LogError(f"{path}: holds only the MCAP magic: no records (the writer died at once)")


def _decoded(path: Path, topics: list[str]) -> Iterator[tuple[str, Any]]:
    """Messages in log-time order through the file's index (needs a complete file): chunk
    after chunk when no two chunks overlap in time (every log this project writes), else
    through the library's priority queue of every message."""
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True, decoder_factories=[FastDecoderFactory()])
        summary = reader.get_summary()
        chunks = chunks_in_time_order(summary, topics) if summary is not None else None
        if chunks is None or summary is None:
            for _, channel, _, msg in reader.iter_decoded_messages(topics=topics):
                yield channel.topic, msg
            return
        yield from _chunk_after_chunk(f, summary, chunks, topics)


def chunks_in_time_order(summary: Summary, topics: list[str]) -> list[ChunkIndex] | None:
    """The chunks that may hold ``topics``, in log-time order, when each one's messages all
    come after the previous one's (in the order the library's queue gives: log time, then
    position in the file); None when some overlap, or a chunk has no index of what it holds."""
    wanted = {cid for cid, ch in summary.channels.items() if ch.topic in topics}
    chunks = []
    for index in summary.chunk_indexes:
        if not index.message_index_offsets:
            return None
        if wanted.intersection(index.message_index_offsets):
            chunks.append(index)
    chunks.sort(key=lambda c: (c.message_start_time, c.chunk_start_offset))
    for before, after in zip(chunks, chunks[1:], strict=False):
        if (before.message_end_time, before.chunk_start_offset) > (
            after.message_start_time, after.chunk_start_offset
        ):
            return None
    return chunks


def _chunk_after_chunk(
    f: BinaryIO, summary: Summary, chunks: list[ChunkIndex], topics: list[str]
) -> Iterator[tuple[str, Any]]:
    """Each chunk read, its messages of ``topics`` sorted by log time (stably: ties keep
    their order in the chunk) and decoded: the library's log-time order without a priority
    queue of every message (0.3-0.5 s of a 20-minute log's read)."""
    factory = FastDecoderFactory()
    decoders: dict[int, Callable[[bytes], Any]] = {}
    wanted = {cid: ch for cid, ch in summary.channels.items() if ch.topic in topics}
    counts = dict.fromkeys(wanted, 0)
    file_size = os.fstat(f.fileno()).st_size
    for index in chunks:
        messages = chunk_messages(read_chunk(f, index, file_size), wanted)
        if any(a[0] > b[0] for a, b in zip(messages, messages[1:], strict=False)):
            messages.sort(key=_log_time)
        for _, channel_id, data in messages:
            channel = wanted[channel_id]
            decoder = decoders.get(channel_id)
            if decoder is None:
                schema = summary.schemas.get(channel.schema_id)
                decoder = factory.decoder_for(channel.message_encoding, schema)
                if decoder is None:
                    raise DecoderNotFoundError(
                        f"no decoder for message encoding {channel.message_encoding}, "
                        f"schema {schema.name if schema else None}"
                    )
                decoders[channel_id] = decoder
            counts[channel_id] += 1
            yield channel.topic, decoder(data)
    _check_counts(summary, wanted, counts)


_RECORD_HEAD = struct.Struct("<BQ")  # opcode, content length
_MESSAGE_HEAD = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_MESSAGE_OPCODE = 0x05


def read_chunk(f: BinaryIO, index: ChunkIndex, file_size: int) -> Chunk:
    """The chunk an index entry points at, its record read whole first: a damaged length
    inside it then fails as damage, not as a request for terabytes. McapError names a
    chunk that runs past the file's end or claims more than MAX_CHUNK_BYTES."""
    start, length = index.chunk_start_offset, index.chunk_length
    if length < _RECORD_HEAD.size or start + length > file_size:
        raise McapError(f"the chunk at byte {start} ({length} bytes) runs past the file's end")
    f.seek(start + _RECORD_HEAD.size)  # past the record's opcode and length
    chunk: Chunk = Chunk.read(ReadDataStream(BytesIO(f.read(length - _RECORD_HEAD.size))))
    if chunk.uncompressed_size > MAX_CHUNK_BYTES:
        raise McapError(
            f"the chunk at byte {start} claims {chunk.uncompressed_size} bytes uncompressed"
        )
    return chunk


def chunk_messages(chunk: Chunk, channels: Container[int]) -> list[tuple[int, int, bytes]]:
    """(log time, channel id, data) of the chunk's messages on ``channels``, in chunk order.
    The chunk is decompressed by the library; its records are walked here, field by field
    as the MCAP specification lays them out, at a third of the library's record-by-record
    cost (0.2 s of a 20-minute log). McapError names a record running past the chunk's end
    or a message shorter than its header."""
    stream, size = get_chunk_data_stream(chunk, validate_crc=True)
    data = stream.read(size)
    out: list[tuple[int, int, bytes]] = []
    offset = 0
    while offset < size:
        if offset + _RECORD_HEAD.size > size:
            raise McapError(f"a record header at byte {offset} runs past its chunk's end")
        opcode, length = _RECORD_HEAD.unpack_from(data, offset)
        start = offset + _RECORD_HEAD.size
        offset = start + length
        if offset > size:
            raise McapError(
                f"a record's length ({length} bytes at byte {start}) runs past its chunk's end"
            )
        if opcode != _MESSAGE_OPCODE:
            continue
        if length < _MESSAGE_HEAD.size:
            raise McapError(f"a message record of {length} bytes, shorter than its header")
        channel_id, _, log_time, _ = _MESSAGE_HEAD.unpack_from(data, start)
        if channel_id in channels:
            out.append((log_time, channel_id, data[start + _MESSAGE_HEAD.size : offset]))
    return out


def _check_counts(summary: Summary, wanted: dict[int, Channel], counts: dict[int, int]) -> None:
    """Every message the file's statistics count was read (none lost to an index that
    misses a chunk, or to a writer that counted what it did not write)."""
    expected = summary.statistics.channel_message_counts if summary.statistics else {}
    for cid, channel in wanted.items():
        if cid in expected and counts[cid] != expected[cid]:
            raise McapError(
                f"topic {channel.topic}: {counts[cid]} of the {expected[cid]} messages "
                "that the file's statistics count could be read"
            )


def _log_time(message: tuple[int, int, bytes]) -> int:
    return message[0]


def _salvaged(path: Path, topics: list[str], counter: list[int]) -> Iterator[tuple[str, Any]]:
    """Messages of every complete chunk in file order; stops quietly at the damage."""
    factory = FastDecoderFactory()
    decoders: dict[int, Any] = {}
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f, validate_crcs=True).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    channel = channels.get(record.channel_id)
                    if channel is None or channel.topic not in topics:
                        continue
                    decoder = decoders.get(channel.id)
                    if decoder is None:
                        decoder = factory.decoder_for(
                            channel.message_encoding, schemas.get(channel.schema_id)
                        )
                        if decoder is None:
                            raise LogError(f"{path}: topic {channel.topic}: cannot decode")
                        decoders[channel.id] = decoder
                    msg = decoder(record.data)
                    counter[0] += 1
                    yield channel.topic, msg
        except LogError:
            raise
        except Exception:  # noqa: BLE001 - any damage ends the salvage
            return


def _indexed(path: Path) -> bool:
    """Whether the file ends in a valid footer and summary (its writer finished)."""
    try:
        with open(path, "rb") as f:
            return make_reader(f).get_summary() is not None
    except Exception:  # noqa: BLE001 - a damaged footer fails in many ways
        return False


def iter_file(path: Path, topics: list[str], warnings: list[str]) -> Iterator[tuple[str, Any]]:
    """Yield (topic, message) of one file: through its index, or salvaged when unfinished."""
    _check_header(path)
    if not _indexed(path):
        reason = "no valid footer: the writer did not finish"
        yield from salvage_file(path, topics, warnings, reason)
        return
    count = 0
    try:
        for item in _decoded(path, topics):
            count += 1
            yield item
    except LogError:
        raise
    except Exception as exc:  # noqa: BLE001 - the library, a decompressor or a definition's
        # parser: each raises its own types on a damaged file
        raise LogError(
            f"{path}: damaged after {count} messages: {type(exc).__name__}: {exc}"
        ) from exc


def salvage_file(
    path: Path, topics: list[str], warnings: list[str], reason: str
) -> Iterator[tuple[str, Any]]:
    """Yield what the complete chunks of a damaged file hold, and say so in ``warnings``."""
    counter = [0]
    yield from _salvaged(path, topics, counter)
    if not counter[0]:
        raise LogError(
            f"{path}: damaged MCAP file with no complete chunk to recover ({reason})"
        )
    warnings.append(
        f"{path.name}: log is truncated or damaged ({reason}); salvaged {counter[0]} messages"
    )


def iter_messages(
    paths: Iterable[Path], topics: list[str], warnings: list[str]
) -> Iterator[tuple[str, Any]]:
    """Yield (topic, message) of every file in turn (see :func:`iter_file`)."""
    for path in paths:
        yield from iter_file(path, topics, warnings)
