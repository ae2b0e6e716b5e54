"""The virtual robot end to end: `selfcal fake-robot` and `selfcal record` as two processes.

A short simulated drive is played by the virtual robot (fake NAV350 over CoLa-A and a
socketcand CAN bus, both on loopback, on one clock) and recorded by the drivers. Both
sensors are shifted by the same playback offset, so in the recorded log a scan's stamp
minus its source stamp must equal the joints' recorded-minus-source offset: the scan lag
(issue 9: within 10 ms). At the end of the log both hold still together (default) or
stop together (``--no-hold``).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from contract.log import read_log
from drivers.sim.manoeuvre import Spiral
from drivers.sim.scanner import ScannerModel
from drivers.sim.simulate import SimConfig, simulate, write

ROOT = Path(__file__).resolve().parents[1]
NAMES = ("front_wheel", "steering")
# From launching the robot to its log's start: the robot gets ready and the recorder starts
# and connects meanwhile, both slower on a busy machine (a late recorder misses the drive).
LEAD_S = 15.0
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def _sim(directory: Path, turns: float) -> dict[str, Path]:
    spiral = Spiral(r_max=1.5, r_min=0.8, turns=turns, accel_time=1.0, still_time=1.0)
    config = SimConfig(seed=3, spiral=spiral, scanner=ScannerModel(beams=360))
    return write(simulate(config), directory, "sim")


@pytest.fixture(scope="module")
def drive(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A 22 s simulated drive, 360 beams a scan."""
    return _sim(tmp_path_factory.mktemp("drive"), 0.3)


def _play_and_record(
    tmp: Path, sim: dict[str, Path], extra: list[str], after_s: float
) -> tuple[subprocess.Popen, dict, Path]:
    """Launch the virtual robot, record it until ``after_s`` past the log's end."""
    ready = tmp / "ready.json"
    cmd = [sys.executable, "-m", "agent.cli", "fake-robot", "--log", str(sim["log"])]
    cmd += ["--robot", str(sim["robot"]), "--nav350-port", "0", "--can-port", "0"]
    cmd += ["--start-at", f"{time.time() + LEAD_S:.3f}", "--ready-file", str(ready), *extra]
    robot = subprocess.Popen(cmd, cwd=ROOT, env=ENV, stdout=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60.0  # generous: a busy machine only takes longer
    while not ready.exists():
        assert robot.poll() is None, robot.communicate(timeout=30)
        assert time.monotonic() < deadline, "no ready file"
        time.sleep(0.05)
    info = json.loads(ready.read_text())
    robot_file = tmp / "record.robot.toml"
    robot_file.write_text(
        sim["robot"].read_text()
        + f'[nav350]\nhost = "127.0.0.1"\nport = {info["nav350_port"]}\nreply_timeout = 2.0\n'
        + f'[can]\ninterface = "socketcand"\nhost = "127.0.0.1"\nport = {info["can_port"]}\n'
        + 'channel = "can0"\n'
    )
    out = tmp / "recorded.mcap"
    seconds = info["end_at"] + after_s - time.time()
    rec = [sys.executable, "-m", "agent.cli", "record", "--robot", str(robot_file)]
    rec += ["--output", str(out), "--seconds", f"{seconds:.2f}"]
    done = subprocess.run(rec, cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return robot, info, out


def _stop(robot: subprocess.Popen) -> str:
    if robot.poll() is None:
        robot.terminate()
    out, _ = robot.communicate(timeout=10)
    return out


def joint_offset_ns(src, rec) -> tuple[np.ndarray, np.ndarray]:
    """Recorded minus source stamp of the recorded joint samples found in the source (by
    their wheel angle, unique while the wheel turns); and the matched source indices."""
    sw, rw = src.joints.positions[:, 0], rec.joints.positions[:, 0]
    step = np.diff(sw) > 0
    turning = np.flatnonzero(np.r_[False, step] & np.r_[step, False])
    i = np.clip(np.searchsorted(sw[turning], rw), 0, len(turning) - 1)
    found = np.abs(sw[turning][i] - rw) < 1e-9
    k = turning[i[found]]
    return rec.joints.stamps_ns[found] - src.joints.stamps_ns[k], k


def scan_matches(src, rec) -> tuple[np.ndarray, np.ndarray]:
    """(recorded index, source index) of each recorded scan whose ranges are a source scan's."""
    s = np.where(np.isfinite(src.scans.ranges), src.scans.ranges, 0.0)
    r = np.where(np.isfinite(rec.scans.ranges), rec.scans.ranges, 0.0)
    pairs = []
    for i, ranges in enumerate(r):
        d = np.abs(s - ranges).mean(axis=1)
        k = int(d.argmin())
        if d[k] < 1e-4:  # the protocol's 1 mm steps; another scan differs by centimetres
            pairs.append((i, k))
    return np.asarray(pairs).reshape(-1, 2).T


def test_scans_and_joints_on_one_clock_and_held_at_the_end(drive, tmp_path):
    extra = ["--clock-start-ms", str((1 << 32) - 10_000), "--drift-ppm", "150"]
    robot, info, out = _play_and_record(tmp_path, drive, extra, after_s=2.5)
    try:
        assert robot.poll() is None  # holding still, not gone
    finally:
        _stop(robot)
    src = read_log(drive["log"], joint_names=NAMES)
    rec = read_log(out, joint_names=NAMES)

    offsets, k = joint_offset_ns(src, rec)
    assert len(k) > 0.9 * np.count_nonzero(np.diff(src.joints.positions[:, 0]) > 0)
    # Every joint sample is stamped with its playback time: one offset, to the microsecond.
    assert np.ptp(offsets) < 10_000, np.ptp(offsets)
    shift = int(np.median(offsets))
    assert abs(shift - (round(info["start_at"] * 1e9) - info["log_t0_ns"])) < 1_000

    i, k = scan_matches(src, rec)
    inner = (k > 0) & (k < len(src.scans.stamps_ns) - 1)  # the first / last are held too
    i, k = i[inner], k[inner]
    assert len(set(k)) > 0.95 * (len(src.scans.stamps_ns) - 2)  # 8 Hz, none missed
    lag_ms = (rec.scans.stamps_ns[i] - src.scans.stamps_ns[k] - shift) / 1e6
    print(
        f"scan lag against joints: median {np.median(lag_ms):.2f} ms, "
        f"range {lag_ms.min():.2f} .. {lag_ms.max():.2f} ms over {len(lag_ms)} scans"
    )
    assert np.all(np.abs(lag_ms) < 10.0), (lag_ms.min(), lag_ms.max())

    # After the log: both hold still, at their rates, until the recording stops.
    end = int(src.joints.stamps_ns[-1]) + shift
    after_j = rec.joints.stamps_ns > end + 1_000_000
    assert np.count_nonzero(after_j) >= 25 * 1.5
    held_joints = rec.joints.positions[after_j]
    np.testing.assert_allclose(
        held_joints, np.broadcast_to(src.joints.positions[-1], held_joints.shape), atol=1e-9
    )
    after_s = rec.scans.stamps_ns > int(src.scans.stamps_ns[-1]) + shift + 10_000_000
    assert np.count_nonzero(after_s) >= 8 * 1.5
    last = np.where(np.isfinite(src.scans.ranges[-1]), src.scans.ranges[-1], 0.0)
    held = np.where(np.isfinite(rec.scans.ranges[after_s]), rec.scans.ranges[after_s], 0.0)
    np.testing.assert_allclose(held, np.broadcast_to(last, held.shape), atol=1e-3)
    np.testing.assert_allclose(np.diff(rec.scans.stamps_ns[after_s]) / 1e9, 0.125, atol=0.005)


def test_without_hold_both_stop_together_at_the_end_of_the_log(tmp_path):
    sim = _sim(tmp_path / "sim", 0.05)
    robot, info, out = _play_and_record(tmp_path, sim, ["--no-hold"], after_s=2.0)
    try:
        assert robot.wait(timeout=5) == 0  # it ended by itself with the log
    finally:
        printed = _stop(robot)
    assert "stopped" in printed
    src = read_log(sim["log"], joint_names=NAMES)
    rec = read_log(out, joint_names=NAMES)
    offsets, _ = joint_offset_ns(src, rec)
    shift = int(np.median(offsets))
    # The last recorded joint sample and scan are the log's last ones: nothing after them.
    assert abs(rec.joints.stamps_ns[-1] - shift - src.joints.stamps_ns[-1]) < 10_000  # us stamps
    np.testing.assert_allclose(rec.joints.positions[-1], src.joints.positions[-1], atol=1e-9)
    i, k = scan_matches(src, rec)
    assert i[-1] == len(rec.scans.stamps_ns) - 1 and k[-1] == len(src.scans.stamps_ns) - 1
    assert np.count_nonzero(k == k[-1]) == 1  # not held: answered once
    lag_ms = (rec.scans.stamps_ns[-1] - src.scans.stamps_ns[-1] - shift) / 1e6
    assert abs(lag_ms) < 10.0, lag_ms


def test_log_schedule_plays_scan_stamps_and_goes_on_parked():
    from drivers.sim.virtual_robot import LogSchedule, PlaybackClock

    clock = PlaybackClock(log_t0_ns=10**18, mono_t0=100.0, wall_t0_ns=2 * 10**18)
    stamps = 10**18 + np.array([50, 175, 301, 425], dtype=np.int64) * 1_000_000
    sched = LogSchedule(clock, stamps, 0.125, clock_start_ms=(1 << 32) - 100, drift_ppm=150.0)
    assert [sched.start(k) for k in range(4)] == pytest.approx([100.05, 100.175, 100.301, 100.425])
    assert sched.start(-1) == pytest.approx(99.925) and sched.start(5) == pytest.approx(100.675)
    for k in range(-3, 8):  # index_at inverts start, before, inside and after the log
        assert sched.index_at(sched.start(k) + 1e-6) == k
        assert sched.index_at(sched.start(k + 1) - 1e-6) == k
    assert sched.sensor_ms(0) == (1 << 32) - 50  # 50 ms after the log t0, which reads -100
    assert sched.sensor_ms(3) == 325  # wrapped
    assert sched.sensor_ms(1000) - sched.sensor_ms(8) == round(992 * 125 * 1.00015)
    assert LogSchedule(clock, stamps, 0.125, hold=False).last == 3


def test_joint_slots_park_before_and_hold_after():
    from drivers.sim.virtual_robot import joint_slots

    stamps = np.array([1000, 1040, 1080], dtype=np.int64)
    before = list(joint_slots(stamps, 40, 900, hold=False))
    assert before == [(920, 0), (960, 0), (1000, 0), (1040, 1), (1080, 2)]
    held = joint_slots(stamps, 40, 1050, hold=True)
    assert [next(held) for _ in range(4)] == [(1080, 2), (1120, 2), (1160, 2), (1200, 2)]
