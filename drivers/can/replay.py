"""Recorded CAN frames: read python-can logs (candump ``.log``, ``.asc``, ``.blf``, ...) or
the raw frames of an MCAP log, decode them to joint samples, or put them back on a bus."""

from __future__ import annotations

import threading
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path

import can
import numpy as np
from cantools.database import Database

from contract.arrays import JointSamples
from contract.log import topic_messages
from drivers.can.config import CanConfig, load_dbc
from drivers.can.fake import Sender
from drivers.can.frames import message_from_frame, stamp_ns
from drivers.can.joints import JointStream
from drivers.pacing import paced


class ReplayError(ValueError):
    """A CAN log that cannot be read; the message names the file."""


def _mcap_frames(path: Path, topic: str) -> Iterator[can.Message]:
    for frame in topic_messages(path, topic):
        yield message_from_frame(frame)


def read_frames(path: str | Path, frames_topic: str = "/can/frames") -> Iterator[can.Message]:
    """The frames of a CAN log, in file order (MCAP: the ``frames_topic`` messages)."""
    path = Path(path)
    if not path.is_file():
        raise ReplayError(f"{path}: no such CAN log")
    try:
        if path.suffix == ".mcap":
            yield from _mcap_frames(path, frames_topic)
            return
        with can.LogReader(path) as reader:
            yield from reader
    except ReplayError:
        raise
    except Exception as exc:  # noqa: BLE001 - each format's reader fails in its own way
        raise ReplayError(f"{path}: not a readable CAN log: {exc}") from exc


def decode_frames(
    frames: Iterable[can.Message],
    config: CanConfig,
    names: Sequence[str],
    db: Database | None = None,
) -> tuple[JointSamples, dict[str, int]]:
    """Run frames through the driver's decoding; the joint samples and the counters."""
    stream = JointStream(config, db or load_dbc(config), names, frame_id="")
    stamps: list[int] = []
    positions: list[list[float]] = []
    for msg in frames:
        for out in stream.feed(msg):
            if out.topic == stream.joints_topic:
                stamps.append(out.stamp_ns)
                positions.append(out.message["position"])
    samples = JointSamples(
        np.asarray(stamps, dtype=np.int64),
        tuple(names),
        np.asarray(positions, dtype=np.float64).reshape(-1, len(names)),
    )
    return samples, stream.stats()


def replay(
    bus: Sender,
    frames: Iterable[can.Message],
    *,
    speed: float = 1.0,
    stop: threading.Event | None = None,
) -> int:
    """Send recorded frames at their recorded pace (``speed`` x real time; inf: at once);
    a frame stamped with no time a log can hold (NaN, inf) cannot be paced and is skipped."""
    sent = 0
    stamped = (m for m in frames if stamp_ns(m.timestamp) is not None)
    for msg in paced(stamped, lambda m: float(m.timestamp), speed=speed, stop=stop):
        bus.send(msg)
        sent += 1
    return sent
