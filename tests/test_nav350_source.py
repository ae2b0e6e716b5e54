"""Nav350Source against the fake's simulated world: contract messages, and the pose and
the scan agreeing with each other (the laser frame and the ROS angle shift)."""

from __future__ import annotations

import math
import time
from types import SimpleNamespace

import numpy as np
import pytest

from contract.messages import yaw_of
from drivers.nav350.config import Nav350Config
from drivers.nav350.fake import FakeNav350
from drivers.nav350.scanfeed import WorldFeed
from drivers.source import LogMessage


def distance_to_segments(points: np.ndarray, seg: np.ndarray) -> np.ndarray:
    p, e = seg[None, :, :2], seg[None, :, 2:] - seg[None, :, :2]
    t = np.clip(np.sum((points[:, None] - p) * e, axis=2) / np.sum(e * e, axis=2), 0.0, 1.0)
    nearest = p + t[..., None] * e
    return np.min(np.linalg.norm(points[:, None] - nearest, axis=2), axis=1)


@pytest.fixture(scope="module")
def world_run():
    from drivers.nav350.source import Nav350Source

    world = WorldFeed(rate_hz=16.0, seed=2, speed=0.001)  # almost still: no motion blur
    msgs: list[LogMessage] = []
    with FakeNav350(world, framing="cola-b", rate_hz=16.0) as fake:
        src = Nav350Source(
            Nav350Config(host="127.0.0.1", port=fake.port, framing="cola-b", scan_rate=16.0),
            pose_topic="/laser_pose",
        )
        src.start()
        t0 = time.monotonic()
        while len(msgs) < 12 and time.monotonic() - t0 < 30.0:
            msgs += src.read(0.3)
        src.stop()
        stats = src.stats()
    return world, msgs, stats, src


def test_scans_and_valid_poses_in_the_contract(world_run):
    _, msgs, stats, src = world_run
    scans = [m for m in msgs if m.topic == "/scan"]
    poses = [m for m in msgs if m.topic == "/laser_pose"]
    assert len(scans) >= 5 and len(poses) == len(scans)
    assert {m.schema for m in scans} == {"sensor_msgs/msg/LaserScan"}
    assert {m.schema for m in poses} == {"geometry_msgs/msg/PoseStamped"}
    assert poses[0].message["header"]["frame_id"] == "map"
    assert stats["connects"] == 1 and stats.get("no_pose", 0) == 0
    last = src.last_scan
    assert last.pose is not None and last.pose.nav_mode == 1
    assert last.reflectors and all(r.range and r.range > 0 for r in last.reflectors)
    assert last.intensities is not None and last.intensities.max() == 60000


def test_pose_places_the_scan_on_the_world(world_run):
    world, msgs, _, _ = world_run
    scan = next(m for m in msgs if m.topic == "/scan").message
    pose = next(m for m in msgs if m.topic == "/laser_pose").message["pose"]
    x, y = pose["position"]["x"], pose["position"]["y"]
    yaw = yaw_of(SimpleNamespace(**pose["orientation"]))
    r = np.asarray(scan["ranges"])
    a = scan["angle_min"] + scan["angle_increment"] * np.arange(len(r))
    ok = np.isfinite(r)
    pts = np.column_stack((x + r[ok] * np.cos(a[ok] + yaw), y + r[ok] * np.sin(a[ok] + yaw)))
    d = distance_to_segments(pts, world.segments)
    assert np.mean(d < 0.05) > 0.95  # 1 cm noise, 0.5% outliers
    # The same scan with the NAV350's own (unshifted) heading would not fit.
    wrong = np.column_stack(
        (x + r[ok] * np.cos(a[ok] + yaw + math.pi), y + r[ok] * np.sin(a[ok] + yaw + math.pi))
    )
    assert np.mean(distance_to_segments(wrong, world.segments) < 0.05) < 0.5


def test_read_waits_at_most_its_timeout_and_stop_is_prompt():
    from drivers.nav350.source import Nav350Source

    src = Nav350Source(Nav350Config(host="127.0.0.1", port=1, backoff_max=0.2))
    src.start()
    t0 = time.monotonic()
    assert src.read(0.3) == []
    assert time.monotonic() - t0 > 0.25  # a busy machine only makes it later
    t0 = time.monotonic()
    src.stop()
    assert time.monotonic() - t0 < 5.0
    assert src.stats()["connect_failures"] >= 1
