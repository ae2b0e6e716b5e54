"""Shared fixtures: the sample data folder and simulated calibration logs (made once)."""

from __future__ import annotations

from pathlib import Path

import pytest

_HERE = Path(__file__).resolve()
# ../shared/data beside the checkout (or beside the folder of git worktrees)
SHARED_DATA = next(
    (p / "shared" / "data" for p in _HERE.parents[1:] if (p / "shared" / "data").is_dir()),
    _HERE.parents[1].parent / "shared" / "data",
)


@pytest.fixture(scope="session")
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        pytest.skip(f"sample data not found at {SHARED_DATA}")
    return SHARED_DATA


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
