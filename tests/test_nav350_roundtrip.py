"""Round trip: scans of a log -> fake NAV350 -> driver -> LaserScan, over a loopback socket.

Equal to the original within the protocol's resolution (1 mm, 0.001 deg), at 8 Hz, with
the sensor clock wrapping during the run; and the whole log through the telegram codec.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from contract.log import read_log
from drivers.nav350.config import Nav350Config
from drivers.nav350.convert import Nav350Scan, ranges_m, ros_angle
from drivers.nav350.fake import FakeNav350
from drivers.nav350.scanfeed import ReplayFeed
from drivers.nav350.source import Nav350Source
from drivers.nav350.telegrams import (
    Channel,
    PoseData,
    parse,
    read_pose_data,
    write_pose_data,
)

MDEG = math.radians(0.001)


@pytest.fixture(scope="module")
def replay(sample_data) -> ReplayFeed:
    return ReplayFeed.from_log(sample_data / "sample_tricycle.mcap")


def beam_angles(msg: dict) -> np.ndarray:
    return msg["angle_min"] + msg["angle_increment"] * np.arange(len(msg["ranges"]))


@pytest.mark.parametrize("framing", ["cola-a", "cola-b"])
def test_log_to_laserscan_at_8_hz(replay, framing):
    scans = replay.scans
    fake = FakeNav350(
        replay, framing=framing, clock_start_ms=(1 << 32) - 1500, clock_drift_ppm=150.0
    ).start()
    cfg = Nav350Config(host="127.0.0.1", port=fake.port, framing=framing, reply_timeout=1.0)
    source = Nav350Source(cfg)
    msgs = []
    try:
        source.start()
        deadline = time.monotonic() + 60.0  # generous: a busy machine only takes longer
        while len(msgs) < 24 and time.monotonic() < deadline:
            msgs += [m for m in source.read(0.2) if m.topic == "/scan"]
    finally:
        source.stop()
        fake.stop()
    served = list(fake.served)
    assert len(msgs) >= 24  # 3 s at 8 Hz (the rate is checked on the stamps below)
    assert len(msgs) >= len(served) - 1  # at most the answer in flight at stop is missing
    stats = source.stats()
    assert stats["connects"] == 1 and "reconnects" not in stats
    assert stats.get("backwards_dropped", 0) == 0 and stats.get("parse_errors", 0) == 0
    assert stats["no_pose"] == stats["answers"]  # the log has no poses: errorCode 4

    orig_angles = scans.angles
    stamps = []
    for m, (k, _, wall_ns) in zip(msgs, served, strict=False):
        d = m.message
        orig = scans.ranges[k % len(scans.stamps_ns)]
        got = np.asarray(d["ranges"], dtype=np.float64)
        assert np.array_equal(np.isinf(got), np.isinf(orig))
        fin = np.isfinite(orig)
        assert np.max(np.abs(got[fin] - orig[fin])) <= 0.001
        assert np.max(np.abs(beam_angles(d) - orig_angles)) < MDEG
        assert d["time_increment"] == pytest.approx(scans.time_increment, rel=1e-6)
        assert d["scan_time"] == pytest.approx(0.125)
        assert d["header"]["frame_id"] == "laser"
        assert len(d["intensities"]) == len(got)
        # The stamp is the host time of the first beam, mapped from the sensor clock.
        assert 0 <= m.stamp_ns - wall_ns < 15_000_000, (m.stamp_ns - wall_ns) / 1e6
        stamps.append(m.stamp_ns)
    period = np.diff(stamps) / 1e9
    assert np.all(period > 0)
    assert np.median(period) == pytest.approx(0.125, abs=0.002)
    assert served[0][1] > served[-1][1]  # the uint32 sensor clock wrapped during the run


@pytest.mark.parametrize("framing", ["cola-a", "cola-b"])
def test_whole_log_through_the_telegrams(replay, framing):
    """Every scan of the sample: encode as the fake does, parse as the driver does."""
    scans = replay.scans
    for k in range(len(scans.stamps_ns)):
        fs = replay.scan(k)
        data = PoseData(
            error_code=4,
            channels=[
                Channel("DIST1", replay.start_angle_mdeg, replay.angle_res_mdeg, k, fs.ranges_mm)
            ],
        )
        back = read_pose_data(parse(write_pose_data(framing, data), framing))
        ch = back.channels[0]
        got = ranges_m(ch)
        orig = scans.ranges[k]
        assert np.array_equal(np.isinf(got), np.isinf(orig))
        fin = np.isfinite(orig)
        assert np.max(np.abs(got[fin] - orig[fin]), initial=0.0) <= 0.001
    assert abs(ros_angle(ch.start_angle_mdeg) - scans.angle_min) < MDEG
    assert abs(math.radians(ch.angle_res_mdeg / 1000) * 1440 - 2 * math.pi) < MDEG


def test_recorded_log_reads_back_like_the_original(replay, tmp_path):
    """Driver output written with the log contract reads back as the same scans."""
    from contract.writer import LogWriter

    fake = FakeNav350(replay, rate_hz=40.0).start()
    cfg = Nav350Config(host="127.0.0.1", port=fake.port, scan_rate=40.0, reply_timeout=1.0)
    source = Nav350Source(cfg)
    path = tmp_path / "rec.mcap"
    try:
        source.start()
        with LogWriter(path) as log:
            n = 0
            deadline = time.monotonic() + 60.0
            while n < 20 and time.monotonic() < deadline:
                for m in source.read(0.2)[: 20 - n]:
                    log.write(m.topic, m.schema, m.message, m.stamp_ns)
                    log.joint_state("/joint_states", m.stamp_ns, ["w"], [0.0])
                    n += 1
    finally:
        source.stop()
        fake.stop()
    back = read_log(path, joint_names=("w",)).scans
    assert back is not None and len(back.stamps_ns) == 20
    # The scans the fake answered with: consecutive, unless a late request made it skip
    # to the scan in progress (a loaded machine), so by index, not as a run from the first.
    served = [k for k, _, _ in list(fake.served)[:20]]
    orig = replay.scans.ranges[served]
    fin = np.isfinite(orig)
    assert np.array_equal(np.isfinite(back.ranges), fin)
    assert np.max(np.abs(back.ranges[fin] - orig[fin])) <= 0.001
    assert abs(back.angle_min - replay.scans.angle_min) < MDEG


def test_scan_fields_in_si_units():
    """A hand-made answer: mm -> m, 0 -> inf, start angle 90 deg -> -90 deg in ROS."""
    vals = np.array([0, 1, 1500, 250000], dtype=np.uint32)
    ch = Channel("DIST1", 90000, 1000, 0, vals)
    r = ranges_m(ch)
    assert np.isinf(r[0]) and r[1] == pytest.approx(0.001) and r[3] == pytest.approx(250.0)
    assert ros_angle(90000) == pytest.approx(-math.pi / 2)
    scan = Nav350Scan(
        stamp_ns=5_000_000_000,
        host_ns=5_200_000_000,
        sensor_ms=0,
        ranges=r,
        angle_min=ros_angle(ch.start_angle_mdeg),
        angle_increment=math.radians(ch.angle_res_mdeg / 1000.0),
        time_increment=0.125 * ch.angle_res_mdeg / 360000.0,
        scan_time=0.125,
    )
    np.testing.assert_allclose(scan.angles, np.radians([-90.0, -89.0, -88.0, -87.0]))
    step_ns = 125_000_000 / 360  # one degree of a 125 ms revolution
    assert scan.beam_times_ns.tolist() == [5_000_000_000 + round(i * step_ns) for i in range(4)]
