"""The named sample drives the tests and benchmarks share, simulated on demand.

Nothing simulated is committed: each sample is a fixed configuration (fixed seed), so the
same call gives the same log, robot file and ground truth on every machine. They match
``selfcal simulate --model M --seed S --people P --name NAME``.
"""

from __future__ import annotations

from pathlib import Path

from drivers.sim.simulate import SimConfig, simulate, write

# A tricycle like the reference robot (its initial guess and box), a person walking by,
# the spiral manoeuvre; and the same drive for a differential robot without people.
SAMPLES: dict[str, SimConfig] = {
    "sample_tricycle": SimConfig(model="tricycle", seed=201, people=1),
    "sample_differential": SimConfig(model="differential", seed=202, people=0),
}

SUFFIXES = {"log": ".mcap", "robot": ".robot.toml", "truth": ".truth.json",
            "trajectory": ".truth_traj.npz"}


def sample_paths(directory: str | Path, name: str) -> dict[str, Path]:
    """Where sample ``name``'s files lie in ``directory`` (log, robot, truth, trajectory)."""
    return {kind: Path(directory) / f"{name}{suffix}" for kind, suffix in SUFFIXES.items()}


def ensure_sample(directory: str | Path, name: str) -> dict[str, Path]:
    """Sample ``name``'s files in ``directory``, simulated only when one is missing."""
    if name not in SAMPLES:
        raise KeyError(f"no sample named {name!r} (known: {', '.join(SAMPLES)})")
    paths = sample_paths(directory, name)
    if not all(path.is_file() for path in paths.values()):
        write(simulate(SAMPLES[name]), directory, name)
    return paths


def ensure_samples(directory: str | Path) -> dict[str, dict[str, Path]]:
    """Every sample's files in ``directory`` (simulated where missing)."""
    return {name: ensure_sample(directory, name) for name in SAMPLES}
