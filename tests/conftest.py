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


# The longest tests, most of their time spent driving in real time: run first, so that on
# several xdist workers (.ci/run) they wait alongside the rest instead of after it.
LONG_FIRST = (
    "test_watch_e2e.py",
    "test_new_user.py",
    "test_lasers_agent_e2e.py",
    "test_agent_e2e.py",
    "test_agent_daemon.py",
    "test_doctor.py",
    "test_virtual_robot.py",
)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The files of ``LONG_FIRST`` first, in its order; the rest as collected (a stable
    sort: pytest-randomly's shuffle, which runs before this hook, stays as it was)."""
    rank = {name: k for k, name in enumerate(LONG_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))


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
