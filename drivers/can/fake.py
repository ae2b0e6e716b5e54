"""Fake robot: joint angles (from a log or the simulator) encoded into CAN frames at 25 Hz.

The encoder is the driver's inverse, through the same DBC and ``[can]`` configuration:
each wheel angle -> its encoder counter (offset by ``counter_start``, wrapped to the
signal's width), each angle (steering) -> raw sensor reading. ``publish`` sends the frames
of each sample on any python-can bus (or anything with a ``send``), paced by the stamps.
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
from drivers.can.section import AngleSignal, CounterSignal
from drivers.pacing import paced

VELOCITY_SIGNAL = "VelocityActual"


class Sender(Protocol):
    def send(self, msg: can.Message, timeout: float | None = None) -> None: ...


def _raw_range(signal: Any) -> tuple[int, int]:
    if signal.is_signed:
        return -(1 << (signal.length - 1)), (1 << (signal.length - 1)) - 1
    return 0, (1 << signal.length) - 1


class JointFrameEncoder:
    """Encode joint positions (rad, in ``config.roles`` order) into the frames the driver
    decodes. ``counter_start``: the counters' offset (one for all, or per role)."""

    def __init__(
        self, config: CanConfig, db: Database, counter_start: int | dict[str, int] = 0
    ) -> None:
        self.config = config
        self.counter_start = counter_start
        self._messages: dict[str, Any] = {}  # name -> cantools Message, in joint order
        self._signals: dict[str, Any] = {}  # role -> cantools Signal
        self._bits: dict[str, int] = {}
        for role, joint in config.joints.items():
            m = self._messages.setdefault(joint.message, db.get_message_by_name(joint.message))
            self._signals[role] = m.get_signal_by_name(joint.signal)
            if isinstance(joint, CounterSignal):
                self._bits[role] = joint.counter_bits or self._signals[role].length
        self._last: dict[str, tuple[int, float]] = {}  # role -> counts, stamp s

    def _start(self, role: str) -> int:
        if isinstance(self.counter_start, dict):
            return int(self.counter_start.get(role, 0))
        return int(self.counter_start)

    def _counter_role(self, role: str | None) -> str:
        if role is not None:
            return role
        return next(r for r, j in self.config.joints.items() if isinstance(j, CounterSignal))

    def wheel_raw(self, wheel_rad: float, role: str | None = None) -> tuple[int, int]:
        """Unwrapped counts and the counter value a wheel signal carries (default: the
        first counter)."""
        role = self._counter_role(role)
        joint = self.config.joints[role]
        assert isinstance(joint, CounterSignal)
        counts = round(wheel_rad / joint.rad_per_count) + self._start(role)
        bits, sig = self._bits[role], self._signals[role]
        raw = counts % (1 << bits)
        signed = sig.is_signed and bits == sig.length
        if signed and raw >= 1 << (bits - 1):
            raw -= 1 << bits
        return counts, raw

    def angle_raw(self, angle_rad: float, role: str = "steering") -> int:
        sig, joint = self._signals[role], self.config.joints[role]
        assert isinstance(joint, AngleSignal)
        value = angle_rad / joint.rad_per_unit
        raw = round((value - float(sig.offset)) / float(sig.scale))
        lo, hi = _raw_range(sig)
        return min(max(raw, lo), hi)

    def sample_frames(self, positions: Sequence[float], stamp_s: float = 0.0) -> list[can.Message]:
        """The frames of one sample (one position per joint role), stamped ``stamp_s``."""
        if len(positions) != len(self.config.joints):
            raise ValueError(f"{len(positions)} positions for joints {list(self.config.joints)}")
        values: dict[str, dict[str, int]] = {name: {} for name in self._messages}
        for (role, joint), position in zip(self.config.joints.items(), positions, strict=True):
            given = values[joint.message]
            if isinstance(joint, CounterSignal):
                counts, given[joint.signal] = self.wheel_raw(float(position), role)
                m = self._messages[joint.message]
                if any(sig.name == VELOCITY_SIGNAL for sig in m.signals):
                    velocity = 0
                    last = self._last.get(role)
                    if last is not None and stamp_s > last[1]:
                        velocity = round((counts - last[0]) / (stamp_s - last[1]))
                    lo, hi = _raw_range(m.get_signal_by_name(VELOCITY_SIGNAL))
                    given[VELOCITY_SIGNAL] = min(max(velocity, lo), hi)
                self._last[role] = (counts, stamp_s)
            else:
                given[joint.signal] = self.angle_raw(float(position), role)
                if joint.status_signal is not None:
                    given[joint.status_signal] = joint.status_ok
        out = []
        for name, m in self._messages.items():
            full = {sig.name: values[name].get(sig.name, 0) for sig in m.signals}
            out.append(
                can.Message(
                    timestamp=stamp_s,
                    arbitration_id=m.frame_id,
                    is_extended_id=bool(m.is_extended_frame),
                    data=m.encode(full, scaling=False, strict=False),
                )
            )
        return out

    def frames(self, first: float, second: float, stamp_s: float = 0.0) -> list[can.Message]:
        """The frames of a two-joint sample (tricycle: wheel, steering; differential: left,
        right), stamped ``stamp_s``, in joint order (the wheel message first)."""
        return self.sample_frames([first, second], stamp_s)


def publish(
    bus: Sender,
    encoder: JointFrameEncoder,
    stamps_ns: Sequence[int] | np.ndarray,
    *positions: Sequence[float] | np.ndarray,
    speed: float = 1.0,
    stop: threading.Event | None = None,
) -> int:
    """Send each sample's frames at its stamp's pace (``speed`` x real time; inf: at once).

    ``positions``: one sequence per joint, in the encoder's role order (wheel, steering).

    Frames carry the sample stamps (a virtual bus with ``preserve_timestamps`` keeps them).
    Returns the number of samples sent; stops early when ``stop`` is set.
    """
    if any(len(p) != len(stamps_ns) for p in positions):
        raise ValueError("stamps and every joint's positions must have the same length")
    sent = 0
    samples = zip(stamps_ns, *positions, strict=True)
    for stamp, *sample in paced(samples, lambda x: int(x[0]) * 1e-9, speed=speed, stop=stop):
        for msg in encoder.sample_frames([float(v) for v in sample], int(stamp) * 1e-9):
            bus.send(msg)
        sent += 1
    return sent


def joint_arrays(
    path: str, names: tuple[str, str] = ("front_wheel", "steering"), topic: str = "/joint_states"
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(stamps ns, wheel rad, steering rad) of a log's joint states, to drive ``publish``."""
    joints = read_log(path, joint_names=names, joints_topic=topic, scan_topic=None).joints
    return joints.stamps_ns, joints.positions[:, 0], joints.positions[:, 1]
