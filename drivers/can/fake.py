"""Fake robot: joint angles (from a log or the simulator) encoded into CAN frames at 25 Hz.

The encoder is the driver's inverse, through the same DBC and ``[can]`` configuration:
wheel angle -> encoder counter (offset by ``counter_start``, wrapped to the signal's
width), steering angle -> raw sensor reading. ``publish`` sends the frames of each sample on
any python-can bus (or anything with a ``send``), paced by the samples' stamps.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from typing import Any, Protocol

import can
import numpy as np
from cantools.database import Database

from contract.log import read_log
from drivers.can.config import CanConfig
from drivers.pacing import paced

VELOCITY_SIGNAL = "VelocityActual"


class Sender(Protocol):
    def send(self, msg: can.Message, timeout: float | None = None) -> None: ...


def _raw_range(signal: Any) -> tuple[int, int]:
    if signal.is_signed:
        return -(1 << (signal.length - 1)), (1 << (signal.length - 1)) - 1
    return 0, (1 << signal.length) - 1


class JointFrameEncoder:
    """Encode (wheel rad, steering rad) into the frames the driver decodes."""

    def __init__(self, config: CanConfig, db: Database, counter_start: int = 0) -> None:
        self.config = config
        self.counter_start = int(counter_start)
        w, s = config.wheel, config.steering
        self._wheel_msg = db.get_message_by_name(w.message)
        self._steer_msg = db.get_message_by_name(s.message)
        self._wheel_sig = self._wheel_msg.get_signal_by_name(w.signal)
        self._steer_sig = self._steer_msg.get_signal_by_name(s.signal)
        self._bits = w.counter_bits or self._wheel_sig.length
        self._last: tuple[int, float] | None = None  # counts, stamp s

    def wheel_raw(self, wheel_rad: float) -> tuple[int, int]:
        """Unwrapped counts and the counter value the wheel signal carries."""
        counts = round(wheel_rad / self.config.wheel.rad_per_count) + self.counter_start
        raw = counts % (1 << self._bits)
        signed = self._wheel_sig.is_signed and self._bits == self._wheel_sig.length
        if signed and raw >= 1 << (self._bits - 1):
            raw -= 1 << self._bits
        return counts, raw

    def steering_raw(self, steering_rad: float) -> int:
        sig = self._steer_sig
        value = steering_rad / self.config.steering.rad_per_unit
        raw = round((value - float(sig.offset)) / float(sig.scale))
        lo, hi = _raw_range(sig)
        return min(max(raw, lo), hi)

    def frames(
        self, wheel_rad: float, steering_rad: float, stamp_s: float = 0.0
    ) -> list[can.Message]:
        """The frames of one sample, stamped ``stamp_s`` (wheel message first)."""
        counts, wheel_raw = self.wheel_raw(wheel_rad)
        values: dict[str, dict[str, int]] = {self._wheel_msg.name: {}, self._steer_msg.name: {}}
        values[self._wheel_msg.name][self.config.wheel.signal] = wheel_raw
        if any(sig.name == VELOCITY_SIGNAL for sig in self._wheel_msg.signals):
            velocity = 0
            if self._last is not None and stamp_s > self._last[1]:
                velocity = round((counts - self._last[0]) / (stamp_s - self._last[1]))
            lo, hi = _raw_range(self._wheel_msg.get_signal_by_name(VELOCITY_SIGNAL))
            values[self._wheel_msg.name][VELOCITY_SIGNAL] = min(max(velocity, lo), hi)
        self._last = (counts, stamp_s)
        s = self.config.steering
        values[self._steer_msg.name][s.signal] = self.steering_raw(steering_rad)
        if s.status_signal is not None:
            values[self._steer_msg.name][s.status_signal] = s.status_ok
        out = []
        for m in (self._wheel_msg, self._steer_msg):
            if m.name not in values:
                continue
            given = values.pop(m.name)
            full = {sig.name: given.get(sig.name, 0) for sig in m.signals}
            data = m.encode(full, scaling=False, strict=False)
            out.append(
                can.Message(
                    timestamp=stamp_s,
                    arbitration_id=m.frame_id,
                    is_extended_id=bool(m.is_extended_frame),
                    data=data,
                )
            )
        return out


def publish(
    bus: Sender,
    encoder: JointFrameEncoder,
    stamps_ns: Sequence[int] | np.ndarray,
    wheel: Sequence[float] | np.ndarray,
    steering: Sequence[float] | np.ndarray,
    *,
    speed: float = 1.0,
    stop: threading.Event | None = None,
) -> int:
    """Send each sample's frames at its stamp's pace (``speed`` x real time; inf: at once).

    Frames carry the sample stamps (a virtual bus with ``preserve_timestamps`` keeps them).
    Returns the number of samples sent; stops early when ``stop`` is set.
    """
    if not len(stamps_ns) == len(wheel) == len(steering):
        raise ValueError("stamps, wheel and steering must have the same length")
    sent = 0
    samples = zip(stamps_ns, wheel, steering, strict=True)
    for stamp, w, s in paced(samples, lambda x: int(x[0]) * 1e-9, speed=speed, stop=stop):
        for msg in encoder.frames(float(w), float(s), int(stamp) * 1e-9):
            bus.send(msg)
        sent += 1
    return sent


def joint_arrays(
    path: str, names: tuple[str, str] = ("front_wheel", "steering"), topic: str = "/joint_states"
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(stamps ns, wheel rad, steering rad) of a log's joint states, to drive ``publish``."""
    joints = read_log(path, joint_names=names, joints_topic=topic, scan_topic=None).joints
    return joints.stamps_ns, joints.positions[:, 0], joints.positions[:, 1]
