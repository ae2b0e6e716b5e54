"""Decoded messages out of MCAP logs: one file, several, or a ROS 2 bag directory.

A file whose writer died before finishing (no valid footer) is salvaged: every complete
chunk is read in file order and a warning says how much was recovered. Errors are
``LogError``s that say in words what is wrong with which file.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
from mcap.decoder import DecoderFactory as _Factory
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory

MAGIC = b"\x89MCAP0\r\n"
_DAMAGE = (McapError, EOFError, ValueError, OSError, struct.error, AssertionError)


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


def decode_joint_state(data: bytes) -> SimpleNamespace | None:
    """A little-endian CDR ``sensor_msgs/msg/JointState`` (names, then position, velocity
    and effort as float64 arrays); None when the bytes do not lay out as one exactly."""
    if len(data) < 16 or data[1] != 1:
        return None
    body = memoryview(data)[4:]
    size = len(body)
    sec, nanosec, n = _STAMP.unpack_from(body, 0)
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
    arrays = []
    for _ in range(3):  # position, velocity, effort
        pos = _align4(pos)
        if pos + 4 > size:
            return None
        (count,) = struct.unpack_from("<I", body, pos)
        pos += 4
        if count:
            pos = (pos + 7) & ~7
        if pos + 8 * count > size:
            return None
        arrays.append(np.frombuffer(body, dtype="<f8", count=count, offset=pos))
        pos += 8 * count
    if size - pos > 7:
        return None
    stamp = SimpleNamespace(sec=sec, nanosec=nanosec)
    return SimpleNamespace(
        header=SimpleNamespace(stamp=stamp, frame_id=frame_id),
        name=names,
        position=arrays[0],
        velocity=arrays[1],
        effort=arrays[2],
    )


_FAST = {
    "sensor_msgs/msg/LaserScan": decode_laser_scan,
    "sensor_msgs/msg/JointState": decode_joint_state,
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
        fast = _FAST.get(schema.name) if schema is not None else None
        if generic is None or fast is None:
            return generic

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
    """Messages in log-time order through the file's index (needs a complete file)."""
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[FastDecoderFactory()])
        for _, channel, _, msg in reader.iter_decoded_messages(topics=topics):
            yield channel.topic, msg


def _salvaged(path: Path, topics: list[str], counter: list[int]) -> Iterator[tuple[str, Any]]:
    """Messages of every complete chunk in file order; stops quietly at the damage."""
    factory = FastDecoderFactory()
    decoders: dict[int, Any] = {}
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f).records:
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
    except _DAMAGE as exc:
        raise LogError(f"{path}: damaged after {count} messages: {exc}") from exc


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
