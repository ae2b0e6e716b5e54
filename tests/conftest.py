"""Shared fixtures: the sample data folder and simulated calibration logs (made once).

Simulated files are made once per test session, also under pytest-xdist: the workers share
one cache folder beside their own temporary folders, each entry made under a file lock by
the first worker that needs it. Under CI (environment variable ``CI`` set, not
"0"/"false") a skipped test is a failed one.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
from collections.abc import Iterator
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def in_ci() -> bool:
    return os.environ.get("CI", "").strip().lower() not in ("", "0", "false", "no")


REAL_DATA = REPO / "tests" / "data"  # real logs carried by the project (tests/data/README.md)
DONE = ".complete"  # written last into a cache entry: the entry is whole


def session_cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The folder this test session's processes share: under xdist the workers' temporary
    folders lie side by side in the session's, so the cache goes there; else in our own."""
    base = tmp_path_factory.getbasetemp()
    root = base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base
    cache = root / "session-cache"
    cache.mkdir(exist_ok=True)
    return cache


@contextlib.contextmanager
def locked(path: Path) -> Iterator[None]:
    """Hold an exclusive lock on ``path`` (a lock file; other processes wait for it)."""
    with open(path, "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


@pytest.fixture(scope="session")
def sample_data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One folder with every sample: the real logs of ``tests/data`` and the simulated
    samples (``drivers.sim.samples``, fixed seeds), simulated once per test session."""
    from drivers.sim.samples import ensure_samples

    cache = session_cache(tmp_path_factory)
    folder = cache / "sample_data"
    with locked(cache / "sample_data.lock"):
        if not (folder / DONE).exists():
            folder.mkdir(exist_ok=True)
            for path in sorted(REAL_DATA.iterdir()):
                link = folder / path.name
                if path.is_file() and path.name != "README.md" and not link.is_symlink():
                    link.symlink_to(path)
            ensure_samples(folder)
            (folder / DONE).touch()
    return folder


@pytest.fixture(scope="session")
def sample_tricycle(sample_data: Path) -> str:
    """The sample tricycle log (a path string, as python-can and the drivers take it)."""
    return str(sample_data / "sample_tricycle.mcap")


# The longest tests (s, roughly, on four workers on two busy cores; a node id, or the start
# of one: all its parameters), most of it driving in real time or calibrating. Under xdist
# (.ci/run: ``-n 4 --dist loadgroup --no-loadscope-reorder``) each worker holds the test (or
# ``xdist_group``: a module whose module-scoped fixtures are expensive) it runs and the next.
# The modules with the longest tests go first, longest first, so that the short ones fill
# the workers around them at the end; a module's tests stay together (its module-scoped
# fixtures are set up once a worker); after a very long test comes a short one from the end,
# so that nothing waits behind it.
LONG = {
    "tests/test_watch_e2e.py::test_a_knocked_laser_is_confirmed_applied_and_a_healthy": 540,
    "tests/test_new_user.py::test_readme_first_hour_from_init_to_a_calibration": 180,
    "tests/test_agent_e2e.py::test_the_robot_calibrates_itself_and_survives_kill_9": 110,
    "tests/test_lasers_agent_e2e.py::test_the_agent_calibrates_two_lasers": 100,
    "tests/test_watch.py::test_the_knocked_laser_drifts_and_the_engine_finds": 56,
    "tests/test_new_user.py::test_far_off_guess_says_so_and_keeps_its_result": 52,
    "tests/test_calibrate_window.py::test_calibrate_start_end_seconds_and_iso": 48,
    "tests/test_virtual_robot.py::test_scans_and_joints_on_one_clock_and_held": 48,
    "tests/test_calibrate.py::test_simulated_manoeuvre_accuracy": 35,
    "tests/test_geometries.py::test_simulated_manoeuvre_calibrates_within_tolerance": 30,
    "tests/test_calibrate.py::test_clocks_that_disagree_beyond_the_box_are_named": 39,
    "tests/test_watch.py::test_healthy_robots_raise_no_drift": 20,
    "tests/test_fast_paths.py::test_parallel_matching_equals_matching_in_process": 33,
    "tests/test_fleet_agent.py::test_the_service_follows_the_real_agent": 33,
    "tests/test_fast_paths.py::test_workers_started_ahead_match_from_the_first_pair": 32,
    "tests/test_cli.py::test_calibrate_sample_writes_result_and_report": 30,
    "tests/test_real_scans.py::test_simulated_240_degree_lagging_scanner": 22,
    "tests/test_nav350_fuzz.py::test_mutated_answers_raise_only_telegram_error": 26,
    "tests/test_lasers_record.py::test_record_two_nav350s_each_on_its_topic": 26,
    "tests/test_virtual_robot.py::test_without_hold_both_stop_together": 26,
    "tests/test_calibrate_window.py::test_calibrate_the_detected_manoeuvre": 24,
    "tests/test_new_user.py::test_bag_directory_calibrates_with_every_output": 22,
    "tests/test_lasers_virtual_robot.py::test_fake_robot_serves_each_laser": 21,
    "tests/test_fleet_e2e.py::test_two_services_share_one_postgresql_database": 21,
    "tests/test_fleet_browser.py::test_the_dashboard_lists_robots": 20,
    "tests/test_agent_daemon.py::test_a_wrong_initial_guess_at_the_edge_is_rejected": 120,
    "tests/test_agent_daemon.py::test_a_manoeuvre_gives_one_accepted_calibration": 77,
    "tests/test_agent_daemon.py::test_requests_arm_cancel_apply": 76,
    "tests/test_lasers_calibrate.py::": 150,  # one xdist group: three module fixtures
    "tests/test_real_scans.py::": 90,  # one xdist group
    "tests/test_lasers_cli.py::": 60,  # one xdist group
    "tests/test_calibrate.py::test_simulated_samples_within_tolerance": 17,
}


FILL_AFTER_S = 60.0  # a test at least this long is followed by a short one


def _expected_s(item: pytest.Item) -> float:
    return next((s for key, s in LONG.items() if item.nodeid.startswith(key)), 0.0)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Modules by their longest ``LONG`` test, longest first, each module's long tests first
    (sorts are stable: otherwise pytest-randomly's shuffle, which runs before, stays)."""
    modules: dict[Path, list[pytest.Item]] = {}
    for item in items:
        modules.setdefault(item.path, []).append(item)
    order = sorted(modules.values(), key=lambda group: -max(map(_expected_s, group)))
    queue = [item for group in order for item in sorted(group, key=lambda i: -_expected_s(i))]
    out: list[pytest.Item] = []
    while queue:
        out.append(queue.pop(0))
        if _expected_s(out[-1]) >= FILL_AFTER_S and queue and not _expected_s(queue[-1]):
            out.append(queue.pop())
    items[:] = out


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo):  # noqa: ANN201
    """Under CI, a skip is a failure: a test that cannot run has not passed."""
    outcome = yield
    report = outcome.get_result()
    if in_ci() and report.skipped and not hasattr(report, "wasxfail"):
        reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else report.longrepr
        report.outcome = "failed"
        report.longrepr = f"skipped under CI (a skip is a failure): {reason}"


@pytest.hookimpl(hookwrapper=True)
def pytest_make_collect_report(collector: pytest.Collector):  # noqa: ANN201
    """Under CI, a module skipped at collection (importorskip, skip at module level) fails."""
    outcome = yield
    report = outcome.get_result()
    if in_ci() and report.skipped:
        reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else report.longrepr
        report.outcome = "failed"
        report.longrepr = f"module skipped under CI (a skip is a failure): {reason}"


@pytest.fixture(scope="session")
def sim_logs(tmp_path_factory: pytest.TempPathFactory):
    """Factory: simulated log paths for a configuration, generated once per session."""
    from drivers.sim.simulate import SimConfig, simulate, write

    cache: dict[str, dict[str, Path]] = {}
    shared = session_cache(tmp_path_factory) / "sim"
    shared.mkdir(exist_ok=True)
    own = tmp_path_factory.mktemp("sim")

    def make(**kwargs) -> dict[str, Path]:
        config = SimConfig(**kwargs)
        text = repr(config)  # dataclasses all the way down: the same text in every worker
        key = hashlib.sha256(text.encode()).hexdigest()[:16]
        if key in cache:
            return cache[key]
        if " at 0x" in text:  # an object without a value repr: this process only
            cache[key] = write(simulate(config), own, f"sim{len(cache)}")
            return cache[key]
        folder = shared / key
        with locked(shared / f"{key}.lock"):
            index = folder / DONE
            if not index.exists():
                paths = write(simulate(config), folder, "sim")
                index.write_text(json.dumps({k: str(v) for k, v in paths.items()}))
            cache[key] = {k: Path(v) for k, v in json.loads(index.read_text()).items()}
        return cache[key]

    return make
