"""The state directory: atomic history, current calibration, exports, corrupt files."""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import pytest
import yaml

from agent.robotfile import load_robot
from agent.store import StateStore, new_id
from agent.times import parse_iso


@pytest.fixture()
def spec(sample_data):
    return load_robot(sample_data / "sample_tricycle.robot.toml")


def _entry(spec, accepted=True, **params):
    p = dict(spec.initial)
    p.update(params)
    return {
        "id": new_id(),
        "accepted": accepted,
        "reasons": [] if accepted else ["test"],
        "parameters": p,
        "uncertainty": {n: 1e-4 for n in p},
        "created": "2026-12-15T00:00:00.000Z",
    }


def test_no_state_starts_from_the_robot_file(tmp_path: Path, spec) -> None:
    store = StateStore(tmp_path, spec)
    assert store.current is None and store.problems == []
    assert store.initial() == spec.initial
    assert not (tmp_path / "current.json").exists()


def test_apply_writes_current_and_exports_in_robot_file_units(tmp_path: Path, spec) -> None:
    store = StateStore(tmp_path, spec)
    entry = _entry(spec, wheel_diameter=0.1530, steering_offset=math.radians(-56.5))
    store.record(entry)
    store.apply(entry, "manoeuvre")
    current = json.loads((tmp_path / "current.json").read_text())
    assert current["id"] == entry["id"] and current["applied"]["by"] == "manoeuvre"
    toml = tomllib.loads((tmp_path / "calibration.toml").read_text())["initial"]
    assert toml["wheel_diameter"] == pytest.approx(0.1530)
    assert toml["steering_offset_deg"] == pytest.approx(-56.5)
    ros = yaml.safe_load((tmp_path / "calibration.yaml").read_text())["/**"]["ros__parameters"]
    assert ros["steering_offset"] == math.radians(-56.5)
    # A new store (the agent restarted) starts from what is in force.
    again = StateStore(tmp_path, spec)
    assert again.initial()["wheel_diameter"] == pytest.approx(0.1530)
    assert again.history()[0]["applied"][0]["by"] == "manoeuvre"


def test_rejected_entry_cannot_be_applied(tmp_path: Path, spec) -> None:
    store = StateStore(tmp_path, spec)
    entry = _entry(spec, accepted=False)
    store.record(entry)
    with pytest.raises(ValueError, match="not accepted"):
        store.apply(entry, "request")
    assert store.current is None


@pytest.mark.parametrize(
    "content",
    [
        "{not json",
        "[1, 2]",
        json.dumps({"id": "x", "parameters": {"wheel_diameter": "big"}}),
        # Found by a fuzz run: each raised out of StateStore(), so the agent did not start,
        # or read NaN as the calibration in force.
        '{"id": "x", "parameters": {"wheel_diameter": 1' + "0" * 5000 + "}}",
        '{"id": "x", "n": ' + "[" * 100_000 + "]" * 100_000 + "}",
        '{"id": "x", "parameters": {"wheel_diameter": NaN}}',
        '{"id": "x", "parameters": {"wheel_diameter": 1' + "0" * 400 + "}}",
        '{"id": "x", "parameters": {"wheel_diameter": true}}',
    ],
)
def test_corrupt_current_is_reported_not_fatal(tmp_path: Path, spec, content: str) -> None:
    (tmp_path / "current.json").write_text(content)
    store = StateStore(tmp_path, spec)
    assert store.current is None
    assert store.initial() == spec.initial
    assert store.problems and store.problems[0].path.name == "current.json"


def test_history_newest_first_with_limit_and_since(tmp_path: Path, spec) -> None:
    store = StateStore(tmp_path, spec)
    ids = []
    for day in (1, 2, 3):
        e = _entry(spec)
        e["id"] = f"2026120{day}T000000Z-00000{day}"
        e["created"] = f"2026-12-0{day}T00:00:00.000Z"
        store.record(e)
        ids.append(e["id"])
    (tmp_path / "history" / "broken.json").write_text("{")
    (tmp_path / "history" / "deep.json").write_text("[" * 100_000 + "]" * 100_000)
    (tmp_path / "history" / "digits.json").write_text('{"n": 1' + "0" * 5000 + "}")
    assert [e["id"] for e in store.history()] == ids[::-1]
    assert [e["id"] for e in store.history(limit=1)] == [ids[2]]
    assert [e["id"] for e in store.history(since=parse_iso("2026-12-02T00:00:00Z"))] == ids[
        :0:-1
    ]
    assert store.entry("../current") is None and store.entry(ids[0])["id"] == ids[0]


def test_record_is_atomic_no_temp_files_left(tmp_path: Path, spec) -> None:
    store = StateStore(tmp_path, spec)
    for _ in range(5):
        store.record(_entry(spec))
    leftovers = [p.name for p in (tmp_path / "history").iterdir() if not p.name.endswith(".json")]
    assert leftovers == []


def test_an_entry_with_a_non_finite_number_is_recorded_as_strict_json(tmp_path, spec) -> None:
    store = StateStore(tmp_path, spec)
    entry = _entry(spec, accepted=False)
    entry["uncertainty"]["wheel_diameter"] = math.nan
    path = store.record(entry)
    assert json.loads(path.read_text())["uncertainty"]["wheel_diameter"] is None
