"""The agent's recorder: rotation, events and /tf_static, retention and pins, a full disk,
windows, salvage of unfinished segments, and a real kill -9 of a recording process."""

from __future__ import annotations

import errno
import io
import json
import math
import os
import re
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.records import Message
from mcap.stream_reader import StreamReader

import agent.recorder as recorder_module
from agent.latency import histogram_percentile
from agent.recorder import EVENTS_TOPIC, TF_STATIC_TOPIC, SegmentRecorder
from agent.recording import record
from agent.salvage import salvage_active
from contract.log import read_log, topic_messages
from contract.messages import joint_state_message, laser_scan_message, yaw_of
from contract.writer import LogWriter
from drivers.source import LogMessage

REPO = Path(__file__).resolve().parents[1]
T0 = 1_700_000_000_000_000_000  # 2023-11-14T22:13:20Z
NAMES = ("front_wheel", "steering")
NAME = re.compile(r"^jarvis-01_\d{8}T\d{6}_\d{6}\.mcap(\.active)?$")


class FakeClock:
    def __init__(self, t: int = T0) -> None:
        self.t = t

    def __call__(self) -> int:
        return self.t

    def advance(self, seconds: float) -> None:
        self.t += int(seconds * 1e9)


def joint(stamp: int, k: int) -> LogMessage:
    msg = joint_state_message(stamp, list(NAMES), [0.01 * k, 0.001 * k])
    return LogMessage("/joint_states", "sensor_msgs/msg/JointState", msg, stamp)


def scan(stamp: int) -> LogMessage:
    msg = laser_scan_message(
        stamp,
        np.full(360, 2.0),
        angle_min=-math.pi,
        angle_increment=2 * math.pi / 360,
        time_increment=1e-4,
        scan_time=0.125,
        range_min=0.1,
        range_max=50.0,
    )
    return LogMessage("/scan", "sensor_msgs/msg/LaserScan", msg, stamp)


def drive(rec: SegmentRecorder, clock: FakeClock, seconds: float, dt: float = 0.04) -> list[int]:
    """Joints every ``dt`` and a scan every 5th step on the fake clock; the joint stamps."""
    stamps = []
    for k in range(int(round(seconds / dt))):
        stamps.append(clock.t)
        rec.write(joint(clock.t, k))
        if k % 5 == 0:
            rec.write(scan(clock.t))
        rec.tick()
        clock.advance(dt)
    return stamps


def finished(log_dir: Path) -> list[Path]:
    return sorted(log_dir.glob("*.mcap"))


def test_rotation_by_the_clock_loses_and_duplicates_nothing(tmp_path):
    clock = FakeClock()
    rec = SegmentRecorder(tmp_path, "jarvis-01", segment_s=1.0, clock=clock)
    stamps = drive(rec, clock, 3.5)
    names = sorted(p.name for p in tmp_path.iterdir())
    assert all(NAME.match(n) for n in names), names
    assert [n.endswith(".active") for n in names] == [False, False, False, True]
    assert names[0].startswith("jarvis-01_20231114T221320_000001")
    rec.close()
    files = finished(tmp_path)
    assert len(files) == 4 and not list(tmp_path.glob("*.active"))
    assert [f.name for f in files] == sorted(f.name for f in files)  # sortable by time
    data = read_log(files, joint_names=NAMES)
    assert data.joints.stamps_ns.tolist() == stamps
    assert data.scans.stamps_ns.tolist() == stamps[::5]
    for f in files:  # each one a finished, indexed file on its own
        with open(f, "rb") as fh:
            assert make_reader(fh).get_summary().statistics.message_count > 0
    assert rec.stats()["counts"]["/joint_states"] == len(stamps)


def test_every_segment_has_the_static_transform_and_the_events(tmp_path):
    clock = FakeClock()
    rec = SegmentRecorder(tmp_path, "jarvis-01", segment_s=1.0, clock=clock)
    rec.set_static_transform(0.194, -0.01, math.radians(1.5))
    for k in range(3):
        rec.tick()  # rotates when due, as the daemon's loop does before writing
        rec.event("state", state=f"s{k}", path=tmp_path, x=math.nan)  # Path as text, NaN null
        drive(rec, clock, 1.0)
    rec.close()
    files = finished(tmp_path)
    assert len(files) == 3
    for k, f in enumerate(files):
        (tf,) = list(topic_messages(f, TF_STATIC_TOPIC))
        (t,) = tf.transforms
        assert (t.header.frame_id, t.child_frame_id) == ("base_link", "laser")
        assert t.transform.translation.x == pytest.approx(0.194)
        assert t.transform.translation.y == pytest.approx(-0.01)
        assert yaw_of(t.transform.rotation) == pytest.approx(math.radians(1.5))
        events = [json.loads(m.data) for m in topic_messages(f, EVENTS_TOPIC)]
        assert [e["kind"] for e in events] == ["state"]
        assert events[0]["state"] == f"s{k}" and events[0]["path"] == str(tmp_path)
        assert events[0]["x"] is None
        assert isinstance(events[0]["t_ns"], int)


def test_retention_deletes_oldest_first_but_never_a_pinned_file(tmp_path):
    clock = FakeClock()
    rec = SegmentRecorder(tmp_path, "jarvis-01", segment_s=1.0, clock=clock)
    drive(rec, clock, 6.1)
    segments = rec.segments()
    assert len(segments) == 6
    size = max(s.size for s in segments)
    oldest, second = segments[0], segments[1]
    token = rec.pin(oldest.start_ns + 1, oldest.end_ns - 1)
    rec.budget = 4 * size  # about the active file plus three finished ones
    deleted = rec.enforce_retention()
    assert oldest.path.exists()  # pinned
    assert deleted and deleted[0] == second.path  # then oldest first
    assert deleted == [s.path for s in segments[1 : 1 + len(deleted)]]
    assert all(not p.exists() for p in deleted)
    assert rec.stats()["deleted"] == [p.name for p in deleted]
    assert rec.enforce_retention() == []  # within the budget now
    rec.unpin(token)
    rec.budget = 3 * size
    assert rec.enforce_retention()[0] == oldest.path  # unpinned: the oldest goes first
    rec.close()
    kinds = [
        json.loads(m.data)["kind"]
        for f in finished(tmp_path)
        for m in topic_messages(f, EVENTS_TOPIC)
    ]
    assert "retention" in kinds
    assert rec.disk_free_bytes() > 0


class FullDisk:
    """A segment file whose writes fail with ENOSPC while ``full`` is set."""

    full = False

    def __init__(self, path: Path) -> None:
        self._f = open(path, "xb")  # noqa: SIM115

    def write(self, data: bytes) -> int:
        if FullDisk.full:
            raise OSError(errno.ENOSPC, "No space left on device")
        return self._f.write(data)

    def flush(self) -> None:
        self._f.flush()

    def tell(self) -> int:
        return self._f.tell()

    def fileno(self) -> int:
        return self._f.fileno()

    def close(self) -> None:
        self._f.close()


def test_a_full_disk_is_counted_not_fatal_and_recording_resumes(tmp_path, monkeypatch):
    monkeypatch.setattr(recorder_module, "open_file", FullDisk)
    monkeypatch.setattr(FullDisk, "full", False)
    clock = FakeClock()
    rec = SegmentRecorder(tmp_path, "jarvis-01", segment_s=10.0, clock=clock, retry_s=2.0)
    before = drive(rec, clock, 1.0)
    FullDisk.full = True
    during = drive(rec, clock, 1.0)  # the first write-out fails, then nothing can be written
    stats = rec.stats()
    assert stats["write_failures"] == 1 and "No space left" in stats["last_error"]
    assert stats["current_file"] is None
    dropped = sum(stats["dropped"].values())
    assert dropped >= len(during)  # every message of the failed period is counted
    FullDisk.full = False
    clock.advance(2.0)
    rec.tick()  # retry: a new segment; the failed one is salvaged
    assert rec.stats()["current_file"] is not None
    after = drive(rec, clock, 1.0)
    rec.close()
    data = read_log(finished(tmp_path), joint_names=NAMES)
    got = set(data.joints.stamps_ns.tolist())
    assert set(before) <= got and set(after) <= got and not got & set(during)
    events = [
        json.loads(m.data) for f in finished(tmp_path) for m in topic_messages(f, EVENTS_TOPIC)
    ]
    assert [e["kind"] for e in events] == ["fault", "salvaged"]
    assert events[0]["source"] == "recorder" and "No space" in events[0]["error"]
    written = rec.stats()["counts"]["/joint_states"]
    assert written + rec.stats()["dropped"]["/joint_states"] == len(before + during + after)


def test_files_for_window_seals_the_active_segment(tmp_path):
    clock = FakeClock()
    rec = SegmentRecorder(tmp_path, "jarvis-01", segment_s=1.0, clock=clock)
    stamps = drive(rec, clock, 4.5)
    segments = rec.segments()
    assert len(segments) == 4
    middle = rec.files_for_window(segments[1].start_ns + 1, segments[2].start_ns + 1)
    assert middle == [segments[1].path, segments[2].path]
    assert rec.files_for_window(T0 - 10**10, T0 - 10**9) == []
    # A window reaching into the file being written: it is sealed and returned finished.
    active = rec.stats()["current_file"]
    recent = rec.files_for_window(stamps[-3], stamps[-1])
    assert [p.name for p in recent] == [active.removesuffix(".active")]
    assert recent[0].exists() and rec.stats()["current_file"] != active
    data = read_log(rec.files_for_window(stamps[0], stamps[-1]), joint_names=NAMES)
    assert data.joints.stamps_ns.tolist() == stamps
    assert rec.seal() is None  # nothing new since
    rec.close()
    # A restart indexes the finished files from their summaries.
    again = SegmentRecorder(tmp_path, "jarvis-01", clock=clock)
    assert again.files_for_window(stamps[0], stamps[-1]) == [s.path for s in rec.segments()]
    again.close()


def test_log_writer_flush_closes_the_chunk(tmp_path):
    buf = io.BytesIO()
    log = LogWriter(buf)
    log.joint_state("/joint_states", T0, list(NAMES), [1.0, 0.0])
    log.flush()
    records = []
    with pytest.raises(Exception):  # noqa: B017 - the unfinished file ends abruptly
        records.extend(StreamReader(io.BytesIO(buf.getvalue())).records)
    assert sum(isinstance(r, Message) for r in records) == 1


def test_salvage_recovers_an_unfinished_file_and_keeps_a_hopeless_one(tmp_path):
    active = tmp_path / "r_20240101T000000_000001.mcap.active"
    f = open(active, "wb")  # noqa: SIM115 - left unfinished on purpose
    log = LogWriter(f)
    for k in range(10):
        log.joint_state("/joint_states", T0 + k, list(NAMES), [k, 0.0])
    log.flush()
    log.joint_state("/joint_states", T0 + 99, list(NAMES), [99, 0.0])  # in no closed chunk
    f.close()
    hopeless = tmp_path / "r_20240101T000100_000002.mcap.active"
    hopeless.write_bytes(b"\x89MCAP0\r\n" + b"\0" * 100)
    (tmp_path / "r_20240101T000000_000001.mcap.tmp").write_bytes(b"half a salvage")
    reports = salvage_active(tmp_path)
    assert [r.messages for r in reports] == [10, 0]
    assert reports[0].output == tmp_path / "r_20240101T000000_000001.mcap"
    assert (reports[0].start_ns, reports[0].end_ns) == (T0, T0 + 9)
    assert reports[1].output is None
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "r_20240101T000000_000001.mcap",
        "r_20240101T000100_000002.mcap.damaged",
    ]
    data = read_log(reports[0].output, joint_names=NAMES, scan_topic=None)
    assert data.joints.stamps_ns.tolist() == [T0 + k for k in range(10)] and not data.warnings


def test_the_recorder_salvages_before_anything_else(tmp_path):
    clock = FakeClock()
    rec = SegmentRecorder(tmp_path, "jarvis-01", segment_s=None, clock=clock)
    stamps = drive(rec, clock, 1.0)
    rec.tick()
    clock.advance(1.0)
    rec.tick()  # written out and fsynced, then "the process dies": no close()
    (left,) = tmp_path.glob("*.active")
    again = SegmentRecorder(tmp_path, "jarvis-01", segment_s=None, clock=clock)
    (report,) = again.salvaged
    assert report.source == left and report.messages == len(stamps) + len(stamps[::5])
    again.close()
    files = finished(tmp_path)
    assert len(files) == 2
    data = read_log(files, joint_names=NAMES)
    assert data.joints.stamps_ns.tolist() == stamps
    (event,) = [json.loads(m.data) for m in topic_messages(files[1], EVENTS_TOPIC)]
    assert event["kind"] == "salvaged" and event["messages"] == report.messages


def test_latency_is_bounded_by_the_chunk_period(tmp_path):
    clock = FakeClock()
    rec = SegmentRecorder(tmp_path, "jarvis-01", clock=clock, chunk_s=0.05)
    drive(rec, clock, 2.0, dt=0.01)
    stats = rec.stats()
    rec.close()
    assert stats["latency_ms"]["p99"] <= 60.0  # 50 ms chunks, ticks every 10 ms
    assert stats["sync_latency_ms"]["max"] <= 1010.0


def test_the_latency_histogram_counts_every_sample_and_differences_give_an_interval(tmp_path):
    clock = FakeClock()
    rec = SegmentRecorder(tmp_path, "jarvis-01", clock=clock, chunk_s=0.05)
    drive(rec, clock, 1.0, dt=0.01)
    clock.advance(0.05)
    rec.tick()  # the last chunk written out
    first = rec.stats()
    # Then a slow loop: a tick every 300 ms, so the samples wait 300, 200 and 100 ms.
    for k in range(30):
        rec.write(joint(clock.t, k))
        clock.advance(0.1)
        if k % 3 == 2:
            rec.tick()
    second = rec.stats()
    rec.close()
    hist1, hist2 = first["latency_hist_ms"], second["latency_hist_ms"]
    assert sum(hist1.values()) == first["latency_ms"]["n"]
    assert sum(hist2.values()) == second["latency_ms"]["n"]
    assert histogram_percentile(hist1, 0.99) <= 100.0  # 50 ms chunks + 50
    later = {k: n - hist1.get(k, 0) for k, n in hist2.items()}
    assert sum(later.values()) == 30
    # The slow interval alone (the whole run's reservoir mixes both).
    assert histogram_percentile(later, 0.99) == 300.0
    assert histogram_percentile(later, 0.5) == 200.0
    assert histogram_percentile(later, 0.2) == 100.0
    assert histogram_percentile({}, 0.99) is None
    assert histogram_percentile({"inf": 1}, 0.5) == math.inf


CHILD = textwrap.dedent(
    """
    import math, sys, time
    from pathlib import Path
    import numpy as np
    from agent.recorder import SegmentRecorder
    from contract.messages import joint_state_message, laser_scan_message
    from drivers.source import LogMessage

    log_dir, progress = Path(sys.argv[1]), open(sys.argv[2], "w", buffering=1)
    rec = SegmentRecorder(log_dir, "jarvis-01", segment_s=2.0)
    rec.set_static_transform(0.194, 0.0, 0.0)
    start = time.monotonic()
    next_joint = next_scan = start
    k = 0
    while True:
        now = time.monotonic()
        if now >= next_joint:
            t = time.time_ns()
            msg = joint_state_message(t, ["front_wheel", "steering"], [0.01 * k, 0.0])
            rec.write(LogMessage("/joint_states", "sensor_msgs/msg/JointState", msg, t))
            progress.write(f"/joint_states {t}\\n")
            next_joint += 0.04
            k += 1
        if now >= next_scan:
            t = time.time_ns()
            msg = laser_scan_message(
                t, np.full(1440, 3.0), angle_min=-math.pi, angle_increment=math.pi / 720,
                time_increment=1e-4, scan_time=0.125, range_min=0.1, range_max=50.0,
            )
            rec.write(LogMessage("/scan", "sensor_msgs/msg/LaserScan", msg, t))
            progress.write(f"/scan {t}\\n")
            next_scan += 0.125
        rec.tick()
        time.sleep(0.005)
    """
)


def test_kill_9_while_recording_loses_at_most_the_last_second(tmp_path):
    log_dir, progress = tmp_path / "logs", tmp_path / "progress.txt"
    script = tmp_path / "child.py"
    script.write_text(CHILD)
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    child = subprocess.Popen([sys.executable, str(script), str(log_dir), str(progress)], env=env)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:  # 3.2 s of recording: 1.2 s in the third file
            lines = progress.read_text().splitlines() if progress.exists() else []
            if len(lines) > 2 and int(lines[-2].split()[1]) - int(lines[0].split()[1]) > 3.2e9:
                break
            assert child.poll() is None, "the recording process died by itself"
            time.sleep(0.05)
        os.kill(child.pid, signal.SIGKILL)
        killed_ns = time.time_ns()
    finally:
        child.kill()
        child.wait(timeout=10)
    written: dict[str, list[int]] = {"/joint_states": [], "/scan": []}
    for line in progress.read_text().splitlines():
        topic, _, stamp = line.partition(" ")
        if stamp.isdigit():
            written[topic].append(int(stamp))
    assert len(list(log_dir.glob("*.active"))) == 1
    assert len(list(log_dir.glob("*.mcap"))) == 1  # it rotated at 2 s
    reports = salvage_active(log_dir)
    assert len(reports) == 1 and reports[0].messages > 0
    data = read_log(sorted(log_dir.glob("*.mcap")), joint_names=NAMES)
    got = {"/joint_states": data.joints.stamps_ns.tolist(), "/scan": data.scans.stamps_ns.tolist()}
    for topic, stamps in written.items():
        assert got[topic] == sorted(set(got[topic])), f"{topic}: duplicates"
        assert set(got[topic]) <= set(stamps), f"{topic}: messages nobody wrote"
        missing = sorted(set(stamps) - set(got[topic]))
        assert all(s > killed_ns - 1_000_000_000 for s in missing), f"{topic}: lost > 1 s"
        # In fact only the open chunk (50 ms) and what was on its way: well under 0.5 s.
        assert all(s > killed_ns - 500_000_000 for s in missing), f"{topic}: lost > 0.5 s"
        assert len(got[topic]) >= 0.8 * len(stamps)
    assert len(list(log_dir.glob("*.active"))) == 0


class TickSource:
    """A driver that yields one joint sample per read, or raises after ``fail_after`` reads."""

    def __init__(self, name: str, fail_after: int | None = None) -> None:
        self.name, self.fail_after, self.reads = name, fail_after, 0

    def start(self) -> None:
        pass

    def read(self, timeout: float) -> list[LogMessage]:
        self.reads += 1
        if self.fail_after is not None and self.reads > self.fail_after:
            raise OSError("bus-off for good")
        time.sleep(0.005)
        return [joint(time.time_ns(), self.reads)]

    def stop(self) -> None:
        pass

    def stats(self) -> dict[str, int]:
        return {"reads": self.reads}


def test_record_goes_on_when_one_driver_fails(tmp_path, capsys):
    good, bad = TickSource("good"), TickSource("bad", fail_after=3)
    out = tmp_path / "drive.mcap"
    counts = record([bad, good], out, threading.Event(), seconds=0.5)
    assert counts["/joint_states"] > 3 + 10 and good.reads > 10
    assert "driver bad failed in read: OSError: bus-off for good" in capsys.readouterr().err
    (event,) = [json.loads(m.data) for m in topic_messages(out, EVENTS_TOPIC)]
    assert event["kind"] == "fault" and event["source"] == "bad"
