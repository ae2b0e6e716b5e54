"""The worker's files read back by the daemon: whatever is in them, an object or None, so a
damaged result refuses its calibration instead of stopping the daemon's loop (found by a
fuzz run: a list, or a file nested 100,000 deep, raised out of ``Agent.step``)."""

from __future__ import annotations

from pathlib import Path

import pytest

from agent.jobs import json_object


@pytest.mark.parametrize("content", [
    "[]", "{", "", "[" * 100_000 + "]" * 100_000, '{"n": 1' + "0" * 5000 + "}", "\udcff",
])
def test_a_file_that_is_no_json_object_reads_as_none(tmp_path: Path, content: str) -> None:
    path = tmp_path / "result.json"
    path.write_bytes(content.encode("utf-8", "surrogateescape"))
    assert json_object(path) is None


def test_an_object_reads_as_itself_and_a_missing_file_as_none(tmp_path: Path) -> None:
    path = tmp_path / "result.json"
    path.write_text('{"parameters": {"wheel_diameter": 0.15}}')
    assert json_object(path) == {"parameters": {"wheel_diameter": 0.15}}
    assert json_object(tmp_path / "none.json") is None


@pytest.mark.parametrize("work, message", [
    ({"stage": "match", "done": 40, "total": 71}, "match 40/71"),
    ({"stage": "match", "done": "x", "total": 10}, "match 0/?"),  # found by a fuzz run
    ({"stage": "match", "done": 10**400, "total": 10}, "match 0/?"),
    ({"stage": ["odd"], "done": None, "total": 0}, "['odd'] 0/?"),
])
def test_the_status_shows_a_job_s_progress_whatever_its_file_holds(work, message) -> None:
    from types import SimpleNamespace

    from agent.status import job_progress

    worker = SimpleNamespace(progress=lambda: work, job=SimpleNamespace(id="j-1"))
    progress = job_progress(SimpleNamespace(worker=worker))  # type: ignore[arg-type]
    assert progress is not None and progress["message"] == message
    assert progress["fraction"] == (40 / 71 if message == "match 40/71" else None)
