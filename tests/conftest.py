"""Shared fixtures: the sample data folder and simulated calibration logs (made once).

Under CI (environment variable ``CI`` set, not "0"/"false") a skipped test is a failed
one, and missing sample data fails loudly instead of skipping.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def in_ci() -> bool:
    return os.environ.get("CI", "").strip().lower() not in ("", "0", "false", "no")


def _find_shared_data() -> Path:
    """``$SELFCAL_SHARED_DATA``, else the first ``shared/data`` beside the repository or a
    folder above it (a git worktree lives deeper than the main checkout)."""
    env = os.environ.get("SELFCAL_SHARED_DATA")
    if env:
        return Path(env)
    for parent in REPO.parents:
        candidate = parent / "shared" / "data"
        if candidate.is_dir():
            return candidate
    return REPO.parent / "shared" / "data"


SHARED_DATA = _find_shared_data()


@pytest.fixture(scope="session")
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        message = f"sample data not found at {SHARED_DATA} (set SELFCAL_SHARED_DATA)"
        if in_ci():
            pytest.fail(message, pytrace=False)
        pytest.skip(message)
    return SHARED_DATA


@pytest.fixture(scope="session")
def sample_tricycle(shared_data: Path) -> str:
    """The sample tricycle log (a path string, as python-can and the drivers take it)."""
    return str(shared_data / "sample_tricycle.mcap")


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

    cache: dict[tuple, dict[str, Path]] = {}
    root = tmp_path_factory.mktemp("sim")

    def make(**kwargs) -> dict[str, Path]:
        key = tuple(sorted(kwargs.items()))
        if key not in cache:
            name = f"sim{len(cache)}"
            cache[key] = write(simulate(SimConfig(**kwargs)), root, name)
        return cache[key]

    return make
