"""The log contract: round trip, and malformed logs give clear errors or salvage."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType

from contract.log import read_log
from contract.mcap_reader import LogError, chunks_in_time_order
from contract.writer import LogWriter

NAMES = ["left_wheel", "right_wheel"]
SCAN = dict(
    angle_min=-math.pi,
    angle_increment=2 * math.pi / 8,
    time_increment=0.001,
    scan_time=0.125,
    range_min=0.05,
    range_max=30.0,
)


def make_log(path, n=50, stamps=None, ranges=None, chunk_size=1 << 20, compression=None):
    stamps = stamps if stamps is not None else [1_000_000_000 + k * 40_000_000 for k in range(n)]
    kw = {} if compression is None else {"compression": compression}
    with LogWriter(path, chunk_size=chunk_size, **kw) as log:
        for k, s in enumerate(stamps):
            log.joint_state("/joint_states", s, NAMES + ["caster"], [0.1 * k, 0.2 * k, 9.0])
            r = ranges if ranges is not None else np.full(8, 2.0 + 0.01 * k)
            log.laser_scan("/scan", s, r, **SCAN)
            log.pose_stamped("/laser_pose", s, 0.01 * k, 0.0, 0.001 * k)
    return path


def test_round_trip(tmp_path):
    path = make_log(tmp_path / "a.mcap")
    data = read_log(path, joint_names=("right_wheel", "left_wheel"), pose_topic="/laser_pose")
    assert data.joints.positions.shape == (50, 2)
    np.testing.assert_allclose(data.joints.positions[3], [0.6, 0.3])
    assert data.scans.ranges.shape == (50, 8)
    assert data.scans.ranges[1, 0] == pytest.approx(2.01, abs=1e-6)
    assert data.scans.angle_increment == pytest.approx(math.pi / 4)
    np.testing.assert_allclose(data.poses.poses[10], [0.1, 0.0, 0.01], atol=1e-12)
    assert not data.warnings


def test_missing_topic_is_named(tmp_path):
    path = make_log(tmp_path / "a.mcap")
    with pytest.raises(LogError, match="topic /scans has no messages"):
        read_log(path, joint_names=tuple(NAMES), scan_topic="/scans")


def test_unknown_joint_names_list_what_the_log_has(tmp_path):
    path = make_log(tmp_path / "a.mcap")
    with pytest.raises(LogError, match=r"joint\(s\) \['front_wheel'\] not found.*caster"):
        read_log(path, joint_names=("front_wheel", "left_wheel"))


def test_non_monotonic_stamps_are_dropped_with_a_warning(tmp_path):
    stamps = [1_000_000_000 + k * 40_000_000 for k in range(20)]
    stamps[7] = stamps[3]
    path = make_log(tmp_path / "a.mcap", stamps=stamps)
    data = read_log(path, joint_names=tuple(NAMES))
    assert len(data.joints.stamps_ns) == 19
    assert np.all(np.diff(data.joints.stamps_ns) > 0)
    assert any("stamp went backwards" in w for w in data.warnings)


def test_nan_and_out_of_range_ranges_become_no_return(tmp_path):
    r = np.array([np.nan, np.inf, 0.01, 31.0, 1.0, 2.0, -1.0, 3.0])
    data = read_log(make_log(tmp_path / "a.mcap", ranges=r), joint_names=tuple(NAMES))
    row = data.scans.ranges[0]
    assert np.isinf(row[[0, 1, 2, 3, 6]]).all()
    np.testing.assert_allclose(row[[4, 5, 7]], [1, 2, 3])


def test_truncated_log_is_salvaged_up_to_the_damage(tmp_path):
    path = make_log(tmp_path / "a.mcap", n=400, chunk_size=4096)
    raw = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(raw[: len(raw) * 2 // 3])
    data = read_log(cut, joint_names=tuple(NAMES))
    assert 100 < len(data.joints.stamps_ns) < 400
    assert any("truncated" in w for w in data.warnings)


@pytest.mark.parametrize(
    "content", [b"", b"garbage", b"not an mcap file at all", b"\x89MCAP0\r\n" + b"\0" * 9]
)
def test_garbage_is_a_clear_error(tmp_path, content):
    path = tmp_path / "bad.mcap"
    path.write_bytes(content)
    with pytest.raises(LogError, match="bad.mcap"):
        read_log(path, joint_names=tuple(NAMES))


def test_missing_file(tmp_path):
    with pytest.raises(LogError, match="no such file"):
        read_log(tmp_path / "none.mcap", joint_names=tuple(NAMES))


def test_sample_logs_read(sample_data):
    data = read_log(sample_data / "sample_tricycle.mcap", joint_names=("front_wheel", "steering"))
    truth = np.load(sample_data / "sample_tricycle.truth_traj.npz")
    assert data.scans.ranges.shape == (len(truth["scan_stamp_ns"]), 1440)  # every scan written
    assert np.array_equal(data.scans.stamps_ns, truth["scan_stamp_ns"])
    assert np.array_equal(data.joints.stamps_ns, truth["joint_stamp_ns"])
    assert data.scans.time_increment * 1440 == pytest.approx(0.125, rel=1e-3)


def test_a_flipped_value_fails_the_chunk_crc_instead_of_reading_wrong(tmp_path):
    path = make_log(tmp_path / "a.mcap", compression=CompressionType.NONE)
    raw = path.read_bytes()
    good = struct.pack("<d", 0.2 * 3)  # a wheel's position in one of the samples
    assert good in raw
    path.write_bytes(raw.replace(good, struct.pack("<d", 123.0), 1))
    with pytest.raises(LogError, match=r"a.mcap: damaged after 0 messages: .*crc"):
        read_log(path, joint_names=tuple(NAMES))


def test_a_chunk_claiming_terabytes_is_damage_not_an_allocation(tmp_path):
    path = make_log(tmp_path / "a.mcap")
    raw = bytearray(path.read_bytes())
    header_length = struct.unpack_from("<Q", raw, 9)[0]  # after the magic and opcode 0x01
    chunk = 8 + 9 + header_length
    assert raw[chunk] == 0x06  # the first chunk record
    struct.pack_into("<Q", raw, chunk + 9 + 16, 1 << 40)  # its uncompressed size
    path.write_bytes(bytes(raw))
    with pytest.raises(LogError, match=r"claims 1099511627776 bytes uncompressed"):
        read_log(path, joint_names=tuple(NAMES))


def test_a_topic_of_another_message_type_is_named(tmp_path):
    path = tmp_path / "a.mcap"
    with LogWriter(path) as log:
        for k in range(5):
            log.pose_stamped("/joint_states", 1_000_000_000 + k, 0.1 * k, 0.0, 0.0)
    with pytest.raises(LogError, match=r"topic /joint_states: message 1 is not a "
                       r"sensor_msgs/msg/JointState \(AttributeError"):
        read_log(path, joint_names=tuple(NAMES), scan_topic=None)


def test_a_flipped_value_fails_its_crc_when_chunks_overlap_in_time_too(tmp_path):
    """Chunks that overlap in log time (a message stamped before those written ahead of it)
    are read through the MCAP library's own reader: its CRCs are checked too."""
    stamps = [1_000_000_000 + k * 40_000_000 for k in range(40)]
    stamps[30] = stamps[2] + 1  # written 31st, stamped between the 3rd and the 4th
    path = make_log(tmp_path / "a.mcap", stamps=stamps, chunk_size=600,
                    compression=CompressionType.NONE)
    with open(path, "rb") as f:  # the library's reader path, not chunk after chunk
        assert chunks_in_time_order(make_reader(f).get_summary(), ["/joint_states"]) is None
    assert read_log(path, joint_names=tuple(NAMES)).joints.positions.shape == (40, 2)
    raw = path.read_bytes()
    good = struct.pack("<d", 0.2 * 3)
    assert good in raw
    path.write_bytes(raw.replace(good, struct.pack("<d", 123.0), 1))
    with pytest.raises(LogError, match=r"a.mcap: damaged after \d+ messages: .*crc"):
        read_log(path, joint_names=tuple(NAMES))
