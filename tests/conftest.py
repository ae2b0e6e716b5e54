"""Shared fixtures: the sample data folder and simulated calibration logs (made once).

Under CI (environment variable ``CI`` set, not "0"/"false") a skipped test is a failed one.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def in_ci() -> bool:
    return os.environ.get("CI", "").strip().lower() not in ("", "0", "false", "no")


REAL_DATA = REPO / "tests" / "data"  # real logs carried by the project (tests/data/README.md)


@pytest.fixture(scope="session")
def sample_data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One folder with every sample: the real logs of ``tests/data`` and the simulated
    samples (``drivers.sim.samples``, fixed seeds), simulated once per test session."""
    from drivers.sim.samples import ensure_samples

    folder = tmp_path_factory.mktemp("sample_data")
    for path in sorted(REAL_DATA.iterdir()):
        if path.is_file() and path.name != "README.md":
            (folder / path.name).symlink_to(path)
    ensure_samples(folder)
    return folder


@pytest.fixture(scope="session")
def sample_tricycle(sample_data: Path) -> str:
    """The sample tricycle log (a path string, as python-can and the drivers take it)."""
    return str(sample_data / "sample_tricycle.mcap")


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
