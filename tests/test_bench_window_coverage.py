"""bench.window_coverage: the drift watch's windows planned over a simulated drive, and
one of them calibrated and scored against the truth."""

from __future__ import annotations

from dataclasses import replace

import pytest

from bench.common import Case, in_memory, sim_config
from bench.window_coverage import main, planned_windows, window_records
from contract.watch import WatchSection
from drivers.sim import drive as legs


@pytest.fixture(scope="module")
def parked_then_driving():
    """70 s parked, then two ordinary loops (about 110 s)."""
    drive = legs.standing_still(70.0).then(legs.ordinary_driving(2))
    return in_memory(Case(replace(sim_config("tricycle", 5), drive=drive)))


def test_windows_are_planned_as_the_watch_plans_them(parked_then_driving):
    log, spec, truth = parked_then_driving
    section = WatchSection()
    windows = planned_windows(log, spec, dict(spec.initial), section)
    first = int(log.joints.stamps_ns[0])
    assert windows and all(w.end_ns - w.start_ns == int(section.window_s * 1e9) for w in windows)
    assert windows[0].start_ns >= first
    gaps = [b.end_ns - a.end_ns for a, b in zip(windows, windows[1:], strict=False)]
    assert all(g >= int(section.every_s * 1e9) for g in gaps)
    # The first windows are all parking: skipped, with the watch's own reason.
    assert "too little motion" in windows[0].skipped
    assert not windows[-1].skipped  # the last one is all driving


def test_a_window_is_calibrated_from_the_truth_and_scored(monkeypatch, parked_then_driving):
    """window_records on a drive: the skipped windows say why, the driven ones carry an
    error against the truth that their sigma covers, and their pairs used and rejected."""
    import bench.window_coverage as wc

    monkeypatch.setattr(wc, "in_memory", lambda case: parked_then_driving)
    records = window_records(("tricycle", "nav350", 5, 2))
    skipped = [r for r in records if "skipped" in r]
    scored = [r for r in records if "skipped" not in r and not r["failure"]]
    assert skipped and scored
    last = scored[-1]
    assert set(last["error"]) == set(parked_then_driving[1].estimated)
    assert last["pairs"] > 0 and isinstance(last["rejected_pairs"], int)
    assert last["rejected_pairs"] >= 0
    for name, error in last["error"].items():
        assert abs(error) < 5.0 * last["sigma"][name], (name, error, last["sigma"][name])


def test_main_rejects_too_short_a_drive(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--loops", "1"])
    assert exc.value.code == 2
    assert "--loops" in capsys.readouterr().err


def test_failures_are_counted_by_reason_most_frequent_first():
    from bench.window_coverage import failure_reasons

    lever = "not exciting enough: unobservable ['laser_x'] (laser_x: turn both ways)"
    failed = [{"failure": "only 3 usable pairs"}, {"failure": lever}, {"failure": lever}]
    assert list(failure_reasons(failed).items()) == [
        ("not exciting enough: unobservable ['laser_x']", 2), ("only 3 usable pairs", 1)]
