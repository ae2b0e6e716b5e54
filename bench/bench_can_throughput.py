"""Throughput of the CAN driver's decoding on one core, against the robot's 50 frames/s.

Run: ``python -m bench.bench_can_throughput [--frames N]``. Measures (1) decoding alone:
frames through JointStream (DBC decode, counter unwrap, pairing, raw-frame and JointState
messages) and (2) the whole driver: frames sent on a python-can virtual bus, received by
CanJointSource's reader thread and read back as log messages. Exit 1 below 10x.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
import uuid

import can

from drivers.can.config import CanConfig, load_dbc
from drivers.can.fake import JointFrameEncoder
from drivers.can.joints import JointStream
from drivers.can.source import CanJointSource

ROBOT_RATE = 50.0  # frames/s: two frames at 25 Hz
NAMES = ("front_wheel", "steering")


def _frames(config: CanConfig, n: int) -> list[can.Message]:
    enc = JointFrameEncoder(config, load_dbc(config), counter_start=2**31 - 1_000_000)
    out: list[can.Message] = []
    for k in range(n // 2):
        t = 1.7e9 + 0.04 * k
        out += enc.frames(0.05 * k, 0.5 * math.sin(0.01 * k), t)
    return out


def bench_decode(config: CanConfig, frames: list[can.Message]) -> float:
    stream = JointStream(config, load_dbc(config), NAMES)
    t0 = time.perf_counter()
    for msg in frames:
        stream.feed(msg)
    elapsed = time.perf_counter() - t0
    assert stream.stats()["samples"] == len(frames) // 2
    return len(frames) / elapsed


def bench_source(config: CanConfig, frames: list[can.Message]) -> float:
    config = config.with_bus(interface="virtual", channel=f"bench-{uuid.uuid4().hex}")
    src = CanJointSource(config, NAMES)
    src.start()
    try:
        while not src.stats()["connected"]:
            time.sleep(0.01)
        with can.Bus(
            interface="virtual", channel=config.bus["channel"], preserve_timestamps=True
        ) as bus:
            t0 = time.perf_counter()
            for msg in frames:
                bus.send(msg)
            got = 0
            while got < len(frames):
                got += sum(m.topic == "/can/frames" for m in src.read(1.0))
            elapsed = time.perf_counter() - t0
    finally:
        src.stop()
    return len(frames) / elapsed


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=40_000)
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})  # one core
    config = CanConfig()
    frames = _frames(config, args.frames)
    decode = bench_decode(config, frames)
    source = bench_source(config, frames)
    print(
        f"decode only : {decode:10.0f} frames/s on one core = {decode / ROBOT_RATE:7.0f} x "
        f"the robot's {ROBOT_RATE:.0f} frames/s"
    )
    print(
        f"whole driver: {source:10.0f} frames/s on one core = {source / ROBOT_RATE:7.0f} x "
        f"(virtual bus -> reader thread -> read())"
    )
    ok = min(decode, source) >= 10 * ROBOT_RATE
    print("PASS: sustains 10x the robot's frame rate" if ok else "FAIL: below 10x")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
