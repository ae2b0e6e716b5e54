"""The recorder at the robot's rates, with and without a calibration running beside it.

Run: ``python -m bench.bench_recorder [--seconds 20]``. Simulated drivers (threads, each
a bounded queue like ``drivers.source``'s) produce joints at 25 Hz, NAV350-like scans of
1440 beams at 8 Hz and raw CAN frames at 50 Hz; the main loop drains them and calls
``SegmentRecorder.write(msg, received_ns=<when the driver produced it>)`` and ``tick()``,
as the daemon does. The same run is made twice: alone, then while ``calib.calibrate``
loops on the sample tricycle (``drivers.sim.samples``, simulated by that process first)
in another process at ``nice 10``.

Figures: messages produced, written and dropped (driver queue + recorder), the driver to
disk latency (produced -> its chunk written to the OS, what a kill -9 cannot lose; p50,
p99, max in ms), the latency to fsync (what a power loss cannot lose; about ``flush_s``
by design) and the bytes per second written. Exit 1 when anything was dropped or the p99
driver-to-disk latency reaches 100 ms. Writes bench/results/recorder.json.

Measured on the 2-core development machine (20 s per run, 1660 messages each):
alone p50 28.6 / p99 61.5 / max 64.4 ms; with the calibration p50 33.5 / p99 61.1 /
max 76.6 ms; nothing dropped; fsync p99 about 1000 ms (flush_s); 50 kB/s written. With
``--chunk-s 1.0`` the files are 11 % smaller (44.8 kB/s) but p99 is 1000 ms.
"""

from __future__ import annotations

import argparse
import json
import math
import queue
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from agent.recorder import SegmentRecorder
from contract.messages import joint_state_message, laser_scan_message, ros_time
from drivers.source import LogMessage

ROOT = Path(__file__).resolve().parents[1]

P99_LIMIT_MS = 100.0
QUEUE = 1000  # per driver, as drivers.source's threaded base

LOAD = """
import os, sys, time
os.nice(10)
from calib.calibrate import calibrate
from contract.log import load_log
from agent.robotfile import load_robot
from drivers.sim.samples import ensure_sample
paths = ensure_sample({data!r}, "sample_tricycle")
spec = load_robot(paths["robot"])
log = load_log(paths["log"], spec)
print("load: calib.calibrate on sample_tricycle", flush=True)
while True:
    calibrate(log, spec)
"""


class SimDriver:
    """A driver thread producing one topic at a fixed rate into a bounded queue."""

    def __init__(self, name: str, rate_hz: float, make: Callable[[int, int], LogMessage]) -> None:
        self.name, self.period, self.make = name, 1.0 / rate_hz, make
        self.queue: queue.Queue[tuple[LogMessage, int]] = queue.Queue(QUEUE)
        self.produced = self.queue_dropped = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()

    def _run(self) -> None:
        due = time.monotonic()
        k = 0
        while not self._stop.is_set():
            due += self.period
            self._stop.wait(max(0.0, due - time.monotonic()))
            if self._stop.is_set():
                return
            stamp = time.time_ns()
            msg = self.make(stamp, k)
            k += 1
            self.produced += 1
            try:
                self.queue.put_nowait((msg, time.time_ns()))
            except queue.Full:
                self.queue_dropped += 1

    def read(self, timeout: float) -> list[tuple[LogMessage, int]]:
        items = []
        try:
            items.append(self.queue.get(timeout=timeout))
            while True:
                items.append(self.queue.get_nowait())
        except queue.Empty:
            pass
        return items


def joints(stamp: int, k: int) -> LogMessage:
    msg = joint_state_message(stamp, ["front_wheel", "steering"], [0.02 * k, math.sin(k / 50)])
    return LogMessage("/joint_states", "sensor_msgs/msg/JointState", msg, stamp)


RNG = np.random.default_rng(1)


def scan(stamp: int, k: int) -> LogMessage:
    ranges = 2.0 + RNG.random(1440) * 8.0
    msg = laser_scan_message(
        stamp,
        ranges,
        angle_min=-math.pi,
        angle_increment=2 * math.pi / 1440,
        time_increment=0.125 / 1440,
        scan_time=0.125,
        range_min=0.1,
        range_max=250.0,
    )
    return LogMessage("/scan", "sensor_msgs/msg/LaserScan", msg, stamp)


def frame(stamp: int, k: int) -> LogMessage:
    msg = {
        "header": {"stamp": ros_time(stamp), "frame_id": ""},
        "id": 0x181 + k % 2,
        "is_rtr": False,
        "is_extended": False,
        "is_error": False,
        "dlc": 8,
        "data": list((k * 2654435761 % 2**64).to_bytes(8, "little")),
    }
    return LogMessage("/can/frames", "can_msgs/msg/Frame", msg, stamp)


def run(seconds: float, log_dir: Path, chunk_s: float) -> dict:
    """Record simulated traffic for ``seconds``; counts, drops and latencies."""
    drivers = [
        SimDriver("joints", 25.0, joints),
        SimDriver("scan", 8.0, scan),
        SimDriver("can", 50.0, frame),
    ]
    rec = SegmentRecorder(log_dir, "bench-robot", segment_s=10.0, chunk_s=chunk_s)
    rec.set_static_transform(0.194, 0.0, 0.0)
    for d in drivers:
        d.start()
    deadline = time.monotonic() + seconds
    try:
        while time.monotonic() < deadline:
            for d in drivers:
                for msg, produced in d.read(timeout=0.005):
                    rec.write(msg, received_ns=produced)
            rec.tick()
    finally:
        for d in drivers:
            d.stop()
        for d in drivers:  # what was still queued
            for msg, produced in d.read(timeout=0.0):
                rec.write(msg, received_ns=produced)
        rec.close()
    stats = rec.stats()
    topics = {"joints": "/joint_states", "scan": "/scan", "can": "/can/frames"}
    produced = {topics[d.name]: d.produced for d in drivers}
    written = {t: stats["counts"].get(t, 0) for t in produced}
    dropped = sum(produced.values()) - sum(written.values())  # queue, recorder, invalid
    return {
        "seconds": seconds,
        "produced": produced,
        "written": written,
        "dropped": dropped,
        "latency_ms": stats["latency_ms"],
        "sync_latency_ms": stats["sync_latency_ms"],
        "bytes_per_s": stats["bytes"] / seconds,
        "files": stats["files"],
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="per run (default 20)")
    parser.add_argument(
        "--chunk-s", type=float, default=0.05, help="chunk write-out period (default 0.05)"
    )
    args = parser.parse_args(argv)
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        data = str(Path(tmp) / "samples")  # the sample tricycle, simulated by the load
        results["alone"] = run(args.seconds, Path(tmp) / "alone", args.chunk_s)
        load = subprocess.Popen(
            [sys.executable, "-c", LOAD.format(data=data)],
            cwd=ROOT,  # the repository on the child's path, as for python -m bench...
            stdout=subprocess.PIPE,
            text=True,
        )
        try:
            print(load.stdout.readline().strip())  # loaded and calibrating
            results["with calibration"] = run(args.seconds, Path(tmp) / "loaded", args.chunk_s)
            loaded_alive = load.poll() is None
        finally:
            load.kill()
            load.wait()
    print(
        f"{'':18} {'written':>8} {'dropped':>7} {'p50 ms':>7} {'p99 ms':>7} {'max ms':>7}"
        f" {'fsync p99 ms':>12} {'kB/s':>6}"
    )
    for name, r in results.items():
        lat, sync = r["latency_ms"], r["sync_latency_ms"]
        print(
            f"{name:18} {sum(r['written'].values()):8d} {r['dropped']:7d} {lat['p50']:7.1f}"
            f" {lat['p99']:7.1f} {lat['max']:7.1f} {sync['p99']:12.1f}"
            f" {r['bytes_per_s'] / 1e3:6.1f}"
        )
    out = ROOT / "bench" / "results"
    out.mkdir(exist_ok=True)
    (out / "recorder.json").write_text(json.dumps(results, indent=2))
    failed = [
        f"{name}: {why}"
        for name, r in results.items()
        for why in (
            [f"{r['dropped']} dropped"] * bool(r["dropped"])
            + [f"p99 {r['latency_ms']['p99']:.1f} ms"] * (r["latency_ms"]["p99"] >= P99_LIMIT_MS)
        )
    ]
    if not loaded_alive:
        failed.append("the calibration load died")
    print("FAIL: " + "; ".join(failed) if failed else "OK: nothing dropped, p99 < 100 ms")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
