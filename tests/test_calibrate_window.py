"""`selfcal calibrate --start/--end/--manoeuvre` and `selfcal inspect` on a simulated drive
with ordinary driving before the manoeuvre, as processes; bad window values exit 2."""

from __future__ import annotations

import json
import math

import pytest

from drivers.sim.truth import errors, table, within_tolerance
from tests.test_new_user import selfcal


@pytest.fixture(scope="module")
def drive(sim_logs):
    from agent.rig import demo_drive

    paths = sim_logs(model="tricycle", seed=3, people=0, drive=demo_drive())
    truth = json.loads(paths["truth"].read_text())
    return paths, truth


def _inspect(paths) -> dict:
    proc = selfcal("inspect", paths["log"], "--robot", paths["robot"], "--json")
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def test_inspect_reports_topics_motion_and_the_manoeuvre(drive):
    paths, _ = drive
    r = _inspect(paths)
    topics = {t["topic"]: t for t in r["topics"]}
    assert topics["/joint_states"]["rate_hz"] == pytest.approx(25.0, rel=0.01)
    assert topics["/scan"]["rate_hz"] == pytest.approx(8.0, rel=0.02)
    assert topics["/scan"]["type"] == "sensor_msgs/msg/LaserScan"
    assert topics["/joint_states"]["gap_count"] == 0
    assert 80 < r["duration_s"] < 90
    # 15 s of ordinary driving first: the manoeuvre starts after it, not at the log's start.
    (m,) = r["manoeuvres"]
    assert 15 < m["start_s"] < 30 and m["end_s"] > m["start_s"] + 40
    assert m["handedness"] == "cw"
    assert m["turn_in"] > 2 * 3.14159 * 0.9 and m["travel"] > 15
    assert r["motion"]["distance"] > m["travel"] and r["motion"]["backward"] == 0.0
    steering = r["joints"]["steering"]
    assert steering["min"] < steering["max"]
    assert [w["options"] for w in r["windows"]] == [["--manoeuvre", "1"], []]
    text = selfcal("inspect", paths["log"], "--robot", paths["robot"]).stdout
    assert "manoeuvres the agent's detector finds" in text and "--manoeuvre 1" in text


def test_inspect_without_robot_and_with_a_gap(drive, tmp_path):
    from mcap.reader import make_reader
    from mcap.writer import Writer

    paths, _ = drive
    cut = tmp_path / "gap.mcap"  # the log with 10..13 s missing
    with open(paths["log"], "rb") as f, open(cut, "wb") as out:
        reader = make_reader(f)
        t0 = reader.get_summary().statistics.message_start_time
        w = Writer(out)
        w.start(profile="ros2", library="test")
        ids: dict[int, int] = {}
        for schema, channel, msg in reader.iter_messages():
            if 10e9 <= msg.log_time - t0 < 13e9:
                continue
            if channel.id not in ids:
                sid = w.register_schema(schema.name, schema.encoding, schema.data)
                ids[channel.id] = w.register_channel(channel.topic, channel.message_encoding, sid)
            w.add_message(ids[channel.id], msg.log_time, msg.data, msg.publish_time)
        w.finish()
    proc = selfcal("inspect", cut, "--json")
    assert proc.returncode == 0, proc.stderr
    r = json.loads(proc.stdout)
    assert "manoeuvres" not in r
    for t in r["topics"]:
        assert t["gap_count"] == 1, t
        assert t["gaps"][0]["start_s"] == pytest.approx(10.0, abs=0.2)
        assert t["gaps"][0]["length_s"] == pytest.approx(3.0, abs=0.2)


def test_calibrate_the_detected_manoeuvre(drive, tmp_path):
    paths, truth = drive
    m = _inspect(paths)["manoeuvres"][0]
    out = tmp_path / "r.json"
    proc = selfcal("calibrate", paths["log"], "--robot", paths["robot"], "--output", out,
                   "--manoeuvre", 1, "--quiet")
    assert proc.returncode == 0, proc.stderr
    result = json.loads(out.read_text())
    window = result["provenance"]["window"]
    assert window["source"] == "manoeuvre" and window["manoeuvre"] == 1
    assert window["start_s"] == pytest.approx(m["window_start_s"], abs=0.05)
    data = result["provenance"]["data"]
    assert data["start_ns"] >= window["start_ns"] and data["end_ns"] <= window["end_ns"]
    assert data["duration_s"] < 75  # the prelude was left out
    # Within the engine's tolerances of the simulator's truth.
    errs = errors(result["parameters"], truth["true"], list(result["parameters"]))
    assert len(errs) >= 6 and all(within_tolerance(errs).values()), table(errs)


def test_calibrate_start_end_seconds_and_iso(drive, tmp_path):
    paths, _ = drive
    out = tmp_path / "r.json"
    proc = selfcal("calibrate", paths["log"], "--robot", paths["robot"], "--output", out,
                   "--start", "20", "--end", "82.5", "--quiet")
    assert proc.returncode in (0, 3), proc.stderr
    w = json.loads(out.read_text())["provenance"]["window"]
    assert w["source"] == "options"
    assert (w["start_s"], w["end_s"]) == (pytest.approx(20.0), pytest.approx(82.5))
    # The same window as ISO-8601 UTC instants.
    out2 = tmp_path / "r2.json"
    proc = selfcal("calibrate", paths["log"], "--robot", paths["robot"], "--output", out2,
                   "--start", w["start"], "--end", w["end"], "--quiet")
    assert proc.returncode in (0, 3), proc.stderr
    w2 = json.loads(out2.read_text())["provenance"]["window"]
    assert abs(w2["start_ns"] - w["start_ns"]) < 1_000_000
    assert abs(w2["end_ns"] - w["end_ns"]) < 1_000_000


BAD = [
    (["--start", "abc"], ["--start", "ISO-8601"]),
    (["--start", "-3"], ["--start", ">= 0"]),
    (["--start", "nan"], ["--start"]),
    (["--start", "50", "--end", "40"], ["--end must be after --start"]),
    (["--start", "500"], ["outside the log"]),
    (["--start", "2020-01-01T00:00:00Z", "--end", "2020-01-01T00:01:00Z"], ["outside the log"]),
    (["--start", "30", "--end", "30.01"], ["joint sample"]),
    (["--manoeuvre", "2"], ["--manoeuvre 2", "1 manoeuvre"]),
    (["--manoeuvre", "0"], ["--manoeuvre"]),
    (["--manoeuvre", "x"], ["--manoeuvre"]),
    (["--manoeuvre", "1", "--start", "3"], ["cannot be combined"]),
]


@pytest.mark.parametrize(("opts", "phrases"), BAD, ids=[" ".join(b[0]) for b in BAD])
def test_bad_window_exits_2(drive, tmp_path, opts, phrases):
    paths, _ = drive
    out = tmp_path / "r.json"
    proc = selfcal("calibrate", paths["log"], "--robot", paths["robot"], "--output", out,
                   *opts, "--quiet")
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    for phrase in phrases:
        assert phrase in proc.stderr, proc.stderr
    assert not out.exists()


def test_no_manoeuvre_in_a_straight_drive(sim_logs, tmp_path):
    from drivers.sim.drive import straight_drive

    paths = sim_logs(model="tricycle", seed=2, people=0, drive=straight_drive(8.0))
    proc = selfcal("calibrate", paths["log"], "--robot", paths["robot"], "--output",
                   tmp_path / "r.json", "--manoeuvre", 1)
    assert proc.returncode == 2 and "finds no manoeuvre" in proc.stderr, proc.stderr
    r = json.loads(selfcal("inspect", paths["log"], "--robot", paths["robot"], "--json").stdout)
    assert r["manoeuvres"] == [] and r["motion"]["distance"] == pytest.approx(8.0, rel=0.05)
    # Odometry under the initial values: a steering offset off by at most its 2.5 deg box
    # turns an 8 m straight by at most 8 tan(2.5 deg) / wheelbase.
    assert abs(r["motion"]["net_turn"]) < 8 * math.tan(math.radians(2.5)) / 0.56


def _file(path, data: bytes):
    path.write_bytes(data)
    return path


@pytest.mark.parametrize(
    ("make", "phrase"),
    [
        (lambda d: d / "missing.mcap", "no such file"),
        (lambda d: _file(d / "empty.mcap", b""), "empty"),
        (lambda d: _file(d / "text.mcap", b"hello"), "not an MCAP"),
        (lambda d: d, "not a ROS 2 bag"),
    ],
    ids=["missing", "empty", "not mcap", "plain directory"],
)
def test_inspect_bad_log_exits_2(tmp_path, make, phrase):
    proc = selfcal("inspect", make(tmp_path))
    assert proc.returncode == 2, proc.stderr
    assert phrase in proc.stderr and "Traceback" not in proc.stderr


def test_inspect_bad_robot_file_exits_2(drive, tmp_path):
    paths, _ = drive
    bad = tmp_path / "bad.toml"
    bad.write_text(paths["robot"].read_text().replace('model = "tricycle"', 'model = "boat"'))
    proc = selfcal("inspect", paths["log"], "--robot", bad)
    assert proc.returncode == 2 and "boat" in proc.stderr, proc.stderr
