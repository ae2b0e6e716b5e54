"""Decode CAN frames into joint readings (rad) through the DBC; count what is wrong.

Each configured joint is a counter (unwrapped per joint) or an angle (scaled, with an
optional status signal); several joints may share one message.

Unknown identifiers are ignored and counted; a known identifier with the wrong length or
data the DBC cannot decode (or a multiplexed message whose frame leaves a joint's signal
out) is counted and logged once per identifier; a frame stamped with no time a log can
hold (NaN, inf, negative) is dropped and counted; error frames are counted, bus-off is
reported. Nothing a frame holds makes ``decode`` raise.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from typing import Any

import can
from cantools.database import Database

from drivers.can.config import CanConfig
from drivers.can.frames import stamp_ns as frame_stamp_ns
from drivers.can.section import AngleSignal, CounterSignal, JointSignal
from drivers.unwrap import CounterUnwrapper

log = logging.getLogger(__name__)

CAN_ERR_BUSOFF = 0x40  # SocketCAN error class bit, in the error frame's identifier
CAN_ERR_RESTARTED = 0x100
LOG_INTERVAL = 10.0  # s: bus-off is logged at most this often (always counted)
COUNTERS = (
    "frames",
    "readings",
    "unknown_id",
    "wrong_dlc",
    "undecodable",
    "rtr",
    "error_frames",
    "bus_off",
    "status_fault",
    "bad_stamp",
)


@dataclass(frozen=True)
class Reading:
    role: str  # the joint role: "wheel", "steering", "left", ...
    value: float  # rad (wheels cumulative)
    stamp_ns: int


@dataclass
class _Joint:
    role: str
    signal: JointSignal
    unwrap: CounterUnwrapper | None = None  # counters
    scale: float = 1.0  # angles: rad per raw unit
    offset: float = 0.0  # angles: rad
    status_bad: bool = False

    def signal_names(self) -> tuple[str, ...]:
        """The DBC signals this joint's reading needs from its frame."""
        s = self.signal
        status = getattr(s, "status_signal", None)
        return (s.signal,) if status is None else (s.signal, status)


@dataclass
class _Target:
    message: Any  # cantools Message
    joints: list[_Joint]


class FrameDecoder:
    """Stateful decoder: unwraps each wheel counter across frames."""

    def __init__(self, config: CanConfig, db: Database) -> None:
        self.config = config
        self.counts = dict.fromkeys(COUNTERS, 0)
        self._logged: set[tuple[str, int]] = set()
        self._bus_off = False
        self._bus_off_logged = -math.inf
        self._targets: dict[tuple[int, bool], _Target] = {}
        self.joints: list[_Joint] = []
        for role, sig_cfg in config.joints.items():
            m = db.get_message_by_name(sig_cfg.message)
            sig = m.get_signal_by_name(sig_cfg.signal)
            if isinstance(sig_cfg, CounterSignal):
                joint = _Joint(role, sig_cfg, CounterUnwrapper(sig_cfg.counter_bits or sig.length))
            else:
                k = sig_cfg.rad_per_unit
                joint = _Joint(role, sig_cfg, None, float(sig.scale) * k, float(sig.offset) * k)
            self.joints.append(joint)
            key = (m.frame_id, bool(m.is_extended_frame))
            self._targets.setdefault(key, _Target(m, [])).joints.append(joint)

    @property
    def wraps(self) -> int:
        return sum(j.unwrap.wraps for j in self.joints if j.unwrap is not None)

    def wraps_by_role(self) -> dict[str, int]:
        return {j.role: j.unwrap.wraps for j in self.joints if j.unwrap is not None}

    def reset(self) -> None:
        """Forget the wheel counters (after a reconnect the counters may have moved far)."""
        for j in self.joints:
            if j.unwrap is not None:
                j.unwrap.reset()

    def _once(self, what: str, can_id: int, text: str) -> None:
        if (what, can_id) not in self._logged and len(self._logged) < 256:
            self._logged.add((what, can_id))
            log.warning("%s (logged once per identifier)", text)

    def _error_frame(self, msg: can.Message) -> None:
        self.counts["error_frames"] += 1
        cls = msg.arbitration_id
        if cls & CAN_ERR_BUSOFF:
            self.counts["bus_off"] += 1
            now = time.monotonic()
            if not self._bus_off and now - self._bus_off_logged > LOG_INTERVAL:
                self._bus_off_logged = now
                log.error("CAN bus-off reported (error frame class 0x%X)", cls)
            self._bus_off = True
        elif cls & CAN_ERR_RESTARTED:
            self._bus_off = False
        self._once("error", cls, f"CAN error frame, class 0x{cls:X}")

    @property
    def bus_off(self) -> bool:
        return self._bus_off

    def decode(self, msg: can.Message) -> list[Reading]:
        """The joint readings a frame carries (none for frames that carry none)."""
        self.counts["frames"] += 1
        stamp_ns = frame_stamp_ns(msg.timestamp)
        if stamp_ns is None:
            self.counts["bad_stamp"] += 1
            self._once("stamp", msg.arbitration_id,
                       f"CAN 0x{msg.arbitration_id:X}: frame stamped {msg.timestamp!r}, dropped")
            return []
        if msg.is_error_frame:
            self._error_frame(msg)
            return []
        key = (msg.arbitration_id, bool(msg.is_extended_id))
        target = self._targets.get(key)
        if target is None:
            self.counts["unknown_id"] += 1
            return []
        if msg.is_remote_frame:
            self.counts["rtr"] += 1
            return []
        self._bus_off = False
        data = bytes(msg.data)
        m = target.message
        if len(data) != m.length or msg.dlc != len(data):
            self.counts["wrong_dlc"] += 1
            self._once(
                "dlc",
                msg.arbitration_id,
                f"CAN 0x{msg.arbitration_id:X} ({m.name}): {len(data)} data bytes "
                f"(dlc {msg.dlc}), the DBC expects {m.length}",
            )
            return []
        try:
            raw = m.decode(data, decode_choices=False, scaling=False)
        except Exception as exc:  # noqa: BLE001 - cantools raises several error types
            self.counts["undecodable"] += 1
            self._once(
                "decode", msg.arbitration_id, f"CAN 0x{msg.arbitration_id:X} ({m.name}): {exc}"
            )
            return []
        absent = [n for j in target.joints for n in j.signal_names() if n not in raw]
        if absent:  # a multiplexed message: this frame's selector leaves them out
            self.counts["undecodable"] += 1
            self._once("mux", msg.arbitration_id, f"CAN 0x{msg.arbitration_id:X} ({m.name}): "
                       f"the frame has no {', '.join(absent)} (multiplexed out)")
            return []
        out = []
        for joint in target.joints:
            if joint.unwrap is not None:
                value = self._counter(joint, raw)
            else:
                value = self._angle(joint, raw, msg)
            if value is not None:
                out.append(Reading(joint.role, value, stamp_ns))
        self.counts["readings"] += len(out)
        return out

    def _counter(self, joint: _Joint, raw: dict) -> float | None:
        count = raw[joint.signal.signal]
        if isinstance(count, float) or joint.unwrap is None:
            return None
        return joint.unwrap.update(count) * joint.signal.rad_per_count  # type: ignore[union-attr]

    def _angle(self, joint: _Joint, raw: dict, msg: can.Message) -> float | None:
        s = joint.signal
        assert isinstance(s, AngleSignal)
        if s.status_signal is not None:
            status = raw[s.status_signal]
            if status != s.status_ok:
                self.counts["status_fault"] += 1
                if not joint.status_bad:
                    log.warning(
                        "CAN %s status %s (ok is %s): reading dropped", joint.role, status,
                        s.status_ok,
                    )
                joint.status_bad = True
                return None
            joint.status_bad = False
        value = float(raw[s.signal]) * joint.scale + joint.offset
        if not math.isfinite(value):
            self.counts["undecodable"] += 1
            self._once(
                "nan", msg.arbitration_id, f"CAN 0x{msg.arbitration_id:X}: {joint.role} {value}"
            )
            return None
        return value
