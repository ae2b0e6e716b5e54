"""Decode CAN frames into joint readings (rad) through the DBC; count what is wrong.

Unknown identifiers are ignored and counted; a known identifier with the wrong length or
data the DBC cannot decode is counted and logged once per identifier; error frames are
counted, bus-off is reported. Nothing a frame holds makes ``decode`` raise.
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
)


@dataclass(frozen=True)
class Reading:
    role: str  # "wheel" or "steering"
    value: float  # rad (wheel cumulative)
    stamp_ns: int


@dataclass
class _Target:
    message: Any  # cantools Message
    roles: list[str]


class FrameDecoder:
    """Stateful decoder: unwraps the wheel counter across frames."""

    def __init__(self, config: CanConfig, db: Database) -> None:
        self.config = config
        self.counts = dict.fromkeys(COUNTERS, 0)
        self._logged: set[tuple[str, int]] = set()
        self._bus_off = False
        self._bus_off_logged = -math.inf
        self._status_bad = False
        self._targets: dict[tuple[int, bool], _Target] = {}
        w, s = config.wheel, config.steering
        for role, name in (("wheel", w.message), ("steering", s.message)):
            m = db.get_message_by_name(name)
            key = (m.frame_id, bool(m.is_extended_frame))
            self._targets.setdefault(key, _Target(m, [])).roles.append(role)
        wheel_sig = db.get_message_by_name(w.message).get_signal_by_name(w.signal)
        self._unwrap = CounterUnwrapper(w.counter_bits or wheel_sig.length)
        steer_sig = db.get_message_by_name(s.message).get_signal_by_name(s.signal)
        self._steer_scale = float(steer_sig.scale) * s.rad_per_unit
        self._steer_offset = float(steer_sig.offset) * s.rad_per_unit

    @property
    def wraps(self) -> int:
        return self._unwrap.wraps

    def reset(self) -> None:
        """Forget the wheel counter (after a reconnect the counter may have moved far)."""
        self._unwrap.reset()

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
        stamp_ns = round(float(msg.timestamp) * 1e9)
        out = []
        for role in target.roles:
            value = self._wheel(raw) if role == "wheel" else self._steering(raw, msg)
            if value is not None:
                out.append(Reading(role, value, stamp_ns))
        self.counts["readings"] += len(out)
        return out

    def _wheel(self, raw: dict) -> float | None:
        count = raw[self.config.wheel.signal]
        if isinstance(count, float):
            return None
        return self._unwrap.update(count) * self.config.wheel.rad_per_count

    def _steering(self, raw: dict, msg: can.Message) -> float | None:
        s = self.config.steering
        if s.status_signal is not None:
            status = raw[s.status_signal]
            if status != s.status_ok:
                self.counts["status_fault"] += 1
                if not self._status_bad:
                    log.warning(
                        "CAN steering status %s (ok is %s): reading dropped", status, s.status_ok
                    )
                self._status_bad = True
                return None
            self._status_bad = False
        value = float(raw[s.signal]) * self._steer_scale + self._steer_offset
        if not math.isfinite(value):
            self.counts["undecodable"] += 1
            self._once("nan", msg.arbitration_id, f"CAN 0x{msg.arbitration_id:X}: steering {value}")
            return None
        return value
