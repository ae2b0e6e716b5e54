"""The CAN checks: the bus opens, frames arrive, each configured message is decoded by the
DBC at its rate, the wheels count, the steering is in range, no error frames; and how far
the frames' stamps are from the host clock."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from agent.doctor.check import Check, fail, ok, warn
from drivers.can.bus import BusOpenError, close_bus, describe, open_bus
from drivers.can.config import load_dbc, with_dbc
from drivers.can.decoder import FrameDecoder

if TYPE_CHECKING:
    from contract.robotfile import RobotFile

STEERING_LIMIT = math.radians(90.0)  # a real steering angle beyond this is a wrong setting


@dataclass
class CanFacts:
    """What the clock check needs: median host receive time minus frame stamp (s)."""

    stamp_lag_s: float | None = None
    checks: list[Check] = field(default_factory=list)


def _steering_offset(spec: RobotFile) -> float:
    p = spec.initial
    return p.get("steering_offset", p.get("steering_offset_forward", 0.0))


def check_can(spec: RobotFile, seconds: float) -> CanFacts:
    """Every CAN check of ``spec``'s ``[can]`` over ``seconds`` of listening."""
    assert spec.can is not None
    facts = CanFacts()
    out = facts.checks
    config = with_dbc(spec.can)
    try:
        db = load_dbc(config)
    except ValueError as exc:
        out.append(fail("can dbc", str(exc), "fix [can] dbc or the messages and signals named"))
        return facts
    where = describe(config.bus)
    try:
        bus = open_bus(config.bus)
    except BusOpenError as exc:
        out.append(fail("can bus", str(exc), "check [can] interface, channel and bitrate "
                        "(ip link show can0: UP), or the socketcand server's host and port"))
        return facts
    decoder = FrameDecoder(config, db)
    ids = {role: db.get_message_by_name(sig.message) for role, sig in config.joints.items()}
    per_id: dict[int, int] = {}
    values: dict[str, list[float]] = {role: [] for role in config.joints}
    lags: list[float] = []
    try:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            msg = bus.recv(timeout=0.1)
            if msg is None:
                continue
            host = time.time()
            if not msg.is_error_frame:
                per_id[msg.arbitration_id] = per_id.get(msg.arbitration_id, 0) + 1
            for reading in decoder.decode(msg):
                values[reading.role].append(reading.value)
                lags.append(host - reading.stamp_ns * 1e-9)
    except Exception as exc:  # noqa: BLE001 - python-can raises many kinds on a lost bus
        out.append(fail("can bus", f"{where}: lost while listening: {exc}",
                        "check the bus (cabling, termination, bus-off)"))
        return facts
    finally:
        close_bus(bus)
    counts = decoder.counts
    if counts["frames"] == 0:
        out.append(fail("can frames", f"{where}: no frame in {seconds:g} s",
                        "check that the drives are powered and the bus is up at the right "
                        "bitrate ([can] bitrate), and the cabling and termination"))
        return facts
    out.append(ok("can frames", f"{where}: {counts['frames']} frames in {seconds:g} s",
                  frames=counts["frames"]))
    if counts["bus_off"]:
        out.append(fail("can errors", f"bus-off reported {counts['bus_off']} time(s)",
                        "check the bitrate, termination and cabling"))
    elif counts["error_frames"]:
        out.append(warn("can errors", f"{counts['error_frames']} error frames",
                        "check the bitrate, termination and cabling"))
    else:
        out.append(ok("can errors", "no error frames"))
    for role, message in ids.items():
        out.append(_message(role, message, per_id.get(message.frame_id, 0), values[role],
                            counts, seconds))
    for role, sig in config.joints.items():
        if values[role]:
            out.append(_joint(spec, role, sig, np.asarray(values[role])))
    if lags:
        facts.stamp_lag_s = float(np.median(lags))
    return facts


def _message(role, message, frames: int, got: list[float], counts, seconds: float) -> Check:  # noqa: ANN001
    name = f"can {role}"
    what = f"{message.name} (0x{message.frame_id:X})"
    if frames == 0:
        return fail(name, f"no {what} frame in {seconds:g} s",
                    f"check [can.{role}] message and the DBC's frame id, and that the device "
                    "sends it")
    if not got:
        return fail(name, f"{frames} {what} frames, none decoded (wrong length "
                    f"{counts['wrong_dlc']}, undecodable {counts['undecodable']}, status "
                    f"not ok {counts['status_fault']})",
                    "the DBC does not match what the device sends: fix [can] dbc, or its "
                    "message length and signals")
    rate = len(got) / seconds
    return ok(name, f"{what} decoded at {rate:.1f} Hz", rate_hz=rate)


def _joint(spec: RobotFile, role: str, sig, q: np.ndarray) -> Check:  # noqa: ANN001
    if sig.kind == "counter":
        turned = float(q.max() - q.min())
        if turned < 1e-3:
            return warn(f"can {role} counting", "the wheel did not turn while listening",
                        "push or drive the robot during selfcal doctor to see its encoder "
                        "count", turned_rad=turned)
        return ok(f"can {role} counting", f"turned {turned:.2f} rad "
                  f"({math.degrees(turned):.0f} deg)", turned_rad=turned)
    scale = spec.initial.get("steering_scale", 1.0)
    real = scale * q + _steering_offset(spec)
    lo, hi = float(real.min()), float(real.max())
    text = (f"reads {math.degrees(float(q.min())):.1f} .. {math.degrees(float(q.max())):.1f} "
            f"deg, {math.degrees(lo):.1f} .. {math.degrees(hi):.1f} deg with the initial "
            "steering offset")
    if max(abs(lo), abs(hi)) > STEERING_LIMIT:
        return fail(f"can {role} range", text + ": beyond +-90 deg",
                    f"check [can.{role}] unit and scale, and [initial] steering_offset_deg",
                    min_rad=lo, max_rad=hi)
    return ok(f"can {role} range", text, min_rad=lo, max_rad=hi)
