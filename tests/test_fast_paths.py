"""The fast paths of issue 12 give what the slow ones gave: the NumPy LaserScan decoder
against the generic CDR decoder, parallel scan matching against matching in-process."""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from contract.mcap_reader import decode_joint_state, decode_laser_scan
from contract.writer import LogWriter

FIELDS = (
    "angle_min",
    "angle_max",
    "angle_increment",
    "time_increment",
    "scan_time",
    "range_min",
    "range_max",
)



def _decoded(path: Path) -> Iterator[tuple[Any, Any]]:
    """(raw record, generically decoded message) of every message in an MCAP file."""
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, _, record, generic in reader.iter_decoded_messages():
            yield record, generic

@pytest.mark.parametrize("frame_id", ["", "l", "laser", "laser_link_front"])
@pytest.mark.parametrize("intensities", [False, True])
def test_fast_scan_decoder_equals_the_generic_one(tmp_path, frame_id, intensities):
    rng = np.random.default_rng(1)
    path = tmp_path / "scans.mcap"
    with LogWriter(path) as w:
        for k, n in enumerate((1, 7, 1440)):
            ranges = rng.uniform(0.1, 30.0, n)
            ranges[0] = math.inf
            w.laser_scan(
                "/scan",
                10**9 * k + 123,
                ranges,
                angle_min=-3.0,
                angle_increment=0.004,
                time_increment=1e-5,
                scan_time=0.125,
                range_min=0.05,
                range_max=30.0,
                frame_id=frame_id,
                intensities=rng.uniform(0, 9, n) if intensities else None,
            )
    for record, generic in _decoded(path):
        fast = decode_laser_scan(record.data)
        assert fast is not None
        assert (fast.header.stamp.sec, fast.header.stamp.nanosec, fast.header.frame_id) == (
            generic.header.stamp.sec,
            generic.header.stamp.nanosec,
            generic.header.frame_id,
        )
        for name in FIELDS:
            assert getattr(fast, name) == getattr(generic, name), name
        np.testing.assert_array_equal(fast.ranges, np.asarray(generic.ranges, np.float32))
        np.testing.assert_array_equal(
            fast.intensities, np.asarray(generic.intensities, np.float32)
        )
        # Bytes that do not lay out as a LaserScan are left to the generic decoder.
        assert decode_laser_scan(record.data[:-8]) is None
        assert decode_laser_scan(record.data + bytes(8)) is None
        assert decode_laser_scan(b"\x00\x00" + record.data[2:]) is None  # big-endian


@pytest.mark.parametrize("names", [["w"], ["front_wheel", "steering"], ["left", "right", "xyz"]])
def test_fast_joint_state_decoder_equals_the_generic_one(tmp_path, names):
    path = tmp_path / "joints.mcap"
    with LogWriter(path) as w:
        for k in range(5):
            w.joint_state(
                "/joint_states", 10**8 * k + 7, names, [0.1 * k + j for j in range(len(names))]
            )
    for record, generic in _decoded(path):
        fast = decode_joint_state(record.data)
        assert fast is not None
        assert (fast.header.stamp.sec, fast.header.stamp.nanosec) == (
            generic.header.stamp.sec,
            generic.header.stamp.nanosec,
        )
        assert fast.name == list(generic.name)
        for field in ("position", "velocity", "effort"):
            np.testing.assert_array_equal(getattr(fast, field), getattr(generic, field))
        assert decode_joint_state(record.data[:-4]) is None
        assert decode_joint_state(record.data + bytes(8)) is None


def test_parallel_matching_equals_matching_in_process(sample_data, monkeypatch):
    """Also while another thread holds a lock: the workers come from a fork server, never
    forked from this (multi-threaded) process, so they cannot inherit the held lock."""
    import threading
    from dataclasses import replace

    from agent.robotfile import load_robot
    from calib import motions
    from calib.calibrate import Settings, calibrate
    from contract.log import load_log

    monkeypatch.setattr(motions, "MIN_PARALLEL_TASKS", 1)  # this short log in parallel too
    spec = load_robot(sample_data / "sample_tricycle.robot.toml")
    log = load_log(sample_data / "sample_tricycle.mcap", spec)
    settings = Settings()
    one = calibrate(log, spec, settings)
    held, release = threading.Lock(), threading.Event()

    def hold() -> None:
        with held:
            release.wait(120)

    holder = threading.Thread(target=hold, daemon=True)
    holder.start()
    try:
        two = calibrate(log, spec, replace(settings, match=replace(settings.match, workers=2)))
    finally:
        release.set()
        holder.join()
    assert one.parameters == two.parameters and one.uncertainty == two.uncertainty


def test_workers_started_ahead_match_from_the_first_pair(sample_data, monkeypatch):
    """Workers started ahead (as `selfcal calibrate` does while it reads the log) match
    every pass from the first pair on, below MIN_PARALLEL_TASKS, with the same result."""
    from dataclasses import replace

    from agent.robotfile import load_robot
    from calib import motions
    from calib.calibrate import Settings, calibrate
    from contract.log import load_log

    spec = load_robot(sample_data / "sample_tricycle.robot.toml")
    log = load_log(sample_data / "sample_tricycle.mcap", spec)
    one = calibrate(log, spec, Settings())
    assert one.pairs < motions.MIN_PARALLEL_TASKS  # without workers ahead: in-process
    settings = replace(Settings(), match=replace(Settings().match, workers=2))
    monkeypatch.setattr(motions, "_matcher", None)
    with motions.match_workers(settings.match) as ahead:
        assert ahead is not None
        two = calibrate(log, spec, settings)
        pool = ahead.pool()
        assert pool is not None and ahead.error is None
        assert len(pool._processes) == 2  # type: ignore[attr-defined]
    assert motions._matcher is None  # nothing was matched in this process
    assert motions._ahead is None  # closed at the block's end
    assert one.parameters == two.parameters and one.uncertainty == two.uncertainty
    with motions.match_workers(Settings().match) as none:  # 1 worker: nothing started
        assert none is None


def test_workers_that_cannot_start_leave_the_matching_to_this_process(monkeypatch):
    """A pool that fails to start (no /dev/shm, a process limit) is not an error: the
    pairs are matched in this process, with the same matches."""
    from dataclasses import replace

    from calib import motions
    from calib.matching import MatchSettings

    t = np.linspace(0.0, 1.0, 200, endpoint=False)
    room = np.vstack([np.column_stack((4 * t - 2, np.full_like(t, y))) for y in (-1.5, 2.0)]
                     + [np.column_stack((np.full_like(t, x), 3.5 * t - 1.5)) for x in (-2, 2)])
    tasks = [(room, room - [dx, 0.0], np.zeros(3), motions.FULL) for dx in (0.05, 0.1, 0.15)]
    settings = replace(MatchSettings(), workers=2)
    alone = list(motions.match_all(tasks, replace(settings, workers=1)))

    def refuse(*_):
        raise OSError("no semaphores here")

    monkeypatch.setattr(motions, "_pool", refuse)
    with motions.match_workers(settings) as ahead:
        assert ahead is not None
        fallen = list(motions.match_all(tasks, settings))
        assert isinstance(ahead.error, OSError)
    assert [m.ok for m in alone] == [True] * 3
    for a, b in zip(alone, fallen, strict=True):
        np.testing.assert_array_equal(a.pose, b.pose)
    np.testing.assert_allclose([m.pose[0] for m in alone], [0.05, 0.1, 0.15], atol=1e-3)


def test_workers_that_die_leave_the_rest_to_this_process():
    """A matching process killed (the OOM killer, say) breaks the workers; the pairs not
    yet matched are matched in this process, with the same matches, instead of waiting
    for ever on the dead process's task."""
    import time
    from concurrent.futures import BrokenExecutor
    from dataclasses import replace

    from calib import motions
    from calib.matching import MatchSettings

    settings = replace(MatchSettings(), workers=2)
    alone = list(motions.match_all(_room_tasks(False), replace(settings, workers=1)))
    with motions.match_workers(settings) as ahead:
        assert ahead is not None
        pool = ahead.pool()
        assert pool is not None
        victim = next(iter(pool._processes.values()))  # type: ignore[attr-defined]
        victim.kill()
        victim.join(30)
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:  # until the executor has seen the death
            try:
                pool.submit(int).result(30)
            except BrokenExecutor:
                break
            time.sleep(0.05)
        matched = list(motions.match_all(_room_tasks(False), settings))
        assert isinstance(ahead.error, BrokenExecutor), ahead.error
        assert ahead.pool() is None
    assert len(matched) == len(alone)
    for a, b in zip(alone, matched, strict=True):
        np.testing.assert_array_equal(a.pose, b.pose)


def test_the_command_line_says_its_workers_failed(sample_data, tmp_path, monkeypatch, capsys):
    """`selfcal calibrate` still answers when its matching workers cannot start, and says
    so on stderr."""
    from agent.cli import main
    from calib import motions

    def refuse(*_):
        raise OSError("no semaphores here")

    monkeypatch.setattr(motions, "_pool", refuse)
    out = tmp_path / "result.json"
    code = main(["calibrate", str(sample_data / "sample_tricycle.mcap"), "--robot",
                 str(sample_data / "sample_tricycle.robot.toml"), "--quiet", "--workers", "2",
                 "--output", str(out)])
    err = capsys.readouterr().err
    assert code == 0 and out.exists(), err
    assert "matched in this process alone" in err and "no semaphores here" in err, err


def test_calibrate_without_report_imports_no_matplotlib(sample_data, tmp_path):
    """`selfcal calibrate` without --report writes no plots, so it does not pay for
    importing Matplotlib (~0.7 s of a 2.5-minute log's few seconds); with it, the plots."""
    import subprocess
    import sys

    log, robot = sample_data / "sample_tricycle.mcap", sample_data / "sample_tricycle.robot.toml"
    probe = (
        "import sys; from agent.cli import main; code = main(sys.argv[1:]); "
        "print('matplotlib' in sys.modules); sys.exit(code)"
    )
    base = [sys.executable, "-c", probe, "calibrate", str(log), "--robot", str(robot), "--quiet"]
    plain = subprocess.run(
        [*base, "--output", str(tmp_path / "a.json")], capture_output=True, text=True, timeout=600
    )
    assert plain.returncode == 0, plain.stderr
    assert plain.stdout.strip().splitlines()[-1] == "False"
    plots = subprocess.run(
        [*base, "--output", str(tmp_path / "b.json"), "--report", str(tmp_path / "plots")],
        capture_output=True, text=True, timeout=600,
    )
    assert plots.returncode == 0, plots.stderr
    assert plots.stdout.strip().splitlines()[-1] == "True"
    assert any((tmp_path / "plots").iterdir())


def _room_tasks(warm: bool) -> list:
    from calib import motions

    t = np.linspace(0.0, 1.0, 200, endpoint=False)
    room = np.vstack([np.column_stack((4 * t - 2, np.full_like(t, y))) for y in (-1.5, 2.0)]
                     + [np.column_stack((np.full_like(t, x), 3.5 * t - 1.5)) for x in (-2, 2)])
    near = np.array([0.004, -0.003, 0.002]) if warm else np.zeros(3)  # a warm start: near
    how = motions.WARM if warm else motions.FULL
    return [(room, room - [dx, 0.0], near + [dx * warm, 0.0, 0.0], how)
            for dx in (0.05, 0.1, 0.15)]


_FORK_PROBE = """
import threading, numpy as np
from dataclasses import replace
from calib import motions
from calib.matching import MatchSettings
t = np.linspace(0.0, 1.0, 200, endpoint=False)
room = np.vstack([np.column_stack((4 * t - 2, np.full_like(t, y))) for y in (-1.5, 2.0)]
                 + [np.column_stack((np.full_like(t, x), 3.5 * t - 1.5)) for x in (-2, 2)])
tasks = [(room, room - [dx, 0.0], np.zeros(3), motions.FULL) for dx in (0.05, 0.1, 0.15)]
settings = replace(MatchSettings(), workers=2)
with motions.match_workers(settings) as ahead:
    poses = [m.pose.tolist() for m in motions.match_all(tasks, settings)]
    print(ahead.method, ahead.error, len(ahead.pool()._processes), motions._matcher is None)
print(poses)
"""


def test_workers_ahead_fork_from_a_caller_without_threads(tmp_path):
    """A caller with no other thread (the command line before it reads the log) forks its
    workers from itself: no fork server to start, no second import of the engine; the
    matches are those of this process."""
    import ast
    import subprocess
    import sys
    from dataclasses import replace

    from calib import motions
    from calib.matching import MatchSettings

    out = subprocess.run(
        [sys.executable, "-c", _FORK_PROBE], capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr
    status, poses = out.stdout.strip().splitlines()[-2:]
    assert status == "fork None 2 True"  # forked, started, 2 workers, nothing matched here
    alone = motions.match_all(_room_tasks(False), replace(MatchSettings(), workers=1))
    for a, b in zip(alone, ast.literal_eval(poses), strict=True):
        np.testing.assert_array_equal(a.pose, b)


def test_workers_ahead_from_the_fork_server_while_another_thread_runs():
    """With another thread running (one that might hold a lock), the workers come from
    the fork server instead, never forked from this process; same matches."""
    import threading
    from dataclasses import replace

    from calib import motions
    from calib.matching import MatchSettings

    settings = replace(MatchSettings(), workers=2)
    alone = list(motions.match_all(_room_tasks(False), replace(settings, workers=1)))
    stop = threading.Event()
    other = threading.Thread(target=stop.wait, args=(120,), daemon=True)
    other.start()
    try:
        with motions.match_workers(settings) as ahead:
            assert ahead is not None and ahead.method == "forkserver"
            ahead_poses = [m.pose for m in motions.match_all(_room_tasks(False), settings)]
            assert ahead.error is None
    finally:
        stop.set()
        other.join()
    for a, b in zip(alone, ahead_poses, strict=True):
        np.testing.assert_array_equal(a.pose, b)


def test_warm_refine_polishes_with_refine_iterations():
    """The refining pass's warm re-polish runs ``refine_iterations`` point-to-line
    iterations (0: ``line_iterations``), in workers as in this process."""
    from dataclasses import replace

    from calib import motions
    from calib.matching import MatchSettings, PairMatcher

    base = replace(MatchSettings(), line_iterations=10, workers=1)
    tasks = _room_tasks(True)

    def polished(iterations: int) -> np.ndarray:
        m = PairMatcher(replace(base, line_iterations=iterations))
        return np.array([m.polish(m.target(t), s, p).pose
                         for t, s, p, _ in tasks])

    def refined(settings: MatchSettings) -> np.ndarray:
        return np.array([m.pose for m in motions.match_all(tasks, settings)])

    one = refined(replace(base, refine_iterations=1))
    np.testing.assert_array_equal(one, polished(1))
    np.testing.assert_array_equal(refined(replace(base, refine_iterations=0)), polished(10))
    assert np.abs(one - polished(10)).max() > 1e-9  # one iteration is not ten
    in_workers = replace(base, refine_iterations=1, workers=2)
    with motions.match_workers(in_workers) as ahead:
        assert ahead is not None and ahead.pool() is not None
        np.testing.assert_array_equal(refined(in_workers), one)
    np.testing.assert_allclose(polished(10)[:, 0], [0.05, 0.1, 0.15], atol=1e-3)


def test_a_pass_polished_again_later_matches_with_first_iterations():
    """Matches a warm refining pass will polish again (``FIRST``) take
    ``first_iterations`` point-to-line iterations, the final ones (``FULL``) take
    ``line_iterations``: in workers as in this process."""
    from dataclasses import replace

    from calib import motions
    from calib.matching import MatchSettings, PairMatcher

    base = replace(MatchSettings(), line_iterations=10, first_iterations=1, workers=1)
    noise = np.random.default_rng(3).normal(0.0, 0.005, (800, 2))  # so that it iterates
    full = [(t, s + noise, p, how) for t, s, p, how in _room_tasks(False)]
    first = [(t, s, p, motions.FIRST) for t, s, p, _ in full]

    def matched(tasks: list, settings: MatchSettings) -> np.ndarray:
        return np.array([m.pose for m in motions.match_all(tasks, settings)])

    def alone(iterations: int) -> np.ndarray:
        m = PairMatcher(replace(base, line_iterations=iterations))
        return np.array([m.match(t, s, p).pose for t, s, p, _ in full])

    np.testing.assert_array_equal(matched(first, base), alone(1))
    np.testing.assert_array_equal(matched(full, base), alone(10))
    assert np.abs(alone(1) - alone(10)).max() > 1e-9  # one iteration is not ten
    in_workers = replace(base, workers=2)
    with motions.match_workers(in_workers) as ahead:
        assert ahead is not None and ahead.pool() is not None
        np.testing.assert_array_equal(matched(first, in_workers), alone(1))


def test_a_warm_re_polish_of_a_scan_with_too_few_points_rejects_the_pair():
    """A key scan that sees nothing in range (a 240-degree view facing open space) has no
    points, or a handful: its pair was rejected in the first pass, and the refining
    pass's warm re-polish rejects it again, as too few points, instead of failing to fit
    normals to it (in this process and in workers)."""
    from dataclasses import replace

    from calib import motions
    from calib.matching import MatchSettings
    from contract.result import DropReason

    base = replace(MatchSettings(), workers=1)
    (target, source, start, _), *_ = _room_tasks(True)
    tasks = [(few, source, start, motions.WARM) for few in (target[:0], target[:1], target[:5])]
    tasks += [(source, few, start, motions.WARM) for few in (target[:0], target[:1])]
    tasks.append((target, source, start, motions.WARM))  # a good pair beside them
    for settings in (base, replace(base, workers=2)):
        with motions.match_workers(settings):
            matches = list(motions.match_all(tasks, settings))
        assert [m.rejected for m in matches[:-1]] == [DropReason.TOO_FEW_POINTS] * 5
        assert matches[-1].ok


def test_a_pair_new_to_the_refining_pass_is_polished_from_odometry():
    """A pair the thinned first pass left out (``POLISH``) is polished from its odometry
    guess with ``line_iterations``, without the KISS-ICP stages (and reflected); a guess
    outside the polish's basin is matched in full instead, even where the polish from it
    would pass the checks at a wrong pose (in this process and in workers). The wrong pose
    is shown with the correspondence distance fixed at 5 cm: the growing one (the default)
    widens the basin enough to bring this room's far guesses home."""
    from dataclasses import replace

    from calib import motions
    from calib.matching import MatchSettings, PairMatcher

    base = replace(MatchSettings(), line_iterations=10, refine_iterations=2, workers=1,
                   line_max_sigmas=0.0, line_kernel_sigmas=2.0)
    near = [(t, s, p, motions.POLISH) for t, s, p, _ in _room_tasks(True)]
    far = [(t, s, p + [0.25, 0.2, 0.3], motions.POLISH) for t, s, p, _ in near]
    truth = [[0.05, 0, 0], [0.1, 0, 0], [0.15, 0, 0]]
    matcher = PairMatcher(base)
    lines = [matcher.target(t) for t, _, _, _ in near]
    polished = [matcher._reflected(q, s, p, matcher.polish(q, s, p))
                for q, (_, s, p, _) in zip(lines, near, strict=True)]
    assert all(m.ok for m in polished)
    wrong = [matcher.polish(matcher.target(t), s, p) for t, s, p, _ in far]
    assert any(m.ok and np.abs(m.pose - x).max() > 0.01 for m, x in zip(wrong, truth, strict=True))
    in_full = [matcher.match(t, s, p) for t, s, p, _ in far]
    np.testing.assert_allclose([m.pose for m in in_full], truth, atol=1e-3)
    for settings in (base, replace(base, workers=2)):
        with motions.match_workers(settings):
            got = list(motions.match_all(near + far, settings))
        np.testing.assert_array_equal([m.pose for m in got[:3]], [m.pose for m in polished])
        np.testing.assert_array_equal([m.pose for m in got[3:]], [m.pose for m in in_full])


def test_the_polish_stops_once_it_converges(monkeypatch):
    """The polish stops at the first step smaller than ``line_stop`` (its heading a tenth of
    it): a coarse stop ends sooner than a fine one, near where the fine one ends."""
    from dataclasses import replace

    import calib.matching as matching

    noise = np.random.default_rng(3).normal(0.0, 0.005, (800, 2))
    tasks = [(t, s + noise, p) for t, s, p, _ in _room_tasks(True)]
    solve = matching._solve3
    steps = []

    def counted(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        steps.append(1)
        return solve(a, b)

    monkeypatch.setattr(matching, "_solve3", counted)

    def polished(stop: float) -> tuple[np.ndarray, int]:
        steps.clear()
        m = matching.PairMatcher(replace(matching.MatchSettings(), line_iterations=30,
                                         line_stop=stop))
        return np.array([m.point_to_line(t, s, p) for t, s, p in tasks]), len(steps)

    (coarse, n_coarse), (fine, n_fine) = polished(1e-3), polished(1e-9)
    assert n_coarse < n_fine <= 30 * len(tasks)
    assert 0 < np.abs(coarse - fine).max() < 1e-3
