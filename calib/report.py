"""What a person reads: the short summary and the PNG plots of a calibration."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from calib.calibrate import Result
from contract.params import human_unit
from contract.se2 import compose, conjugate, relative

DECIMALS = {"deg": 3, "ms": 2, "mm": 2, "": 5}


def display(name: str, value: float | None) -> str:
    """A parameter in human units: degrees for angles, mm for lengths, ms for time."""
    if value is None:
        return "-"
    factor, unit = human_unit(name)
    return f"{value * factor:.{DECIMALS[unit]}f} {unit}".rstrip()


def summary(result: Result) -> str:
    lines = [
        f"robot {result.robot} ({result.model}): {result.pairs} pairs used, "
        f"{result.rejected_pairs} rejected, {result.evaluations} evaluations, "
        f"{result.elapsed_s:.1f} s",
        f"cost (sum of squared position errors) {result.cost_initial:.4g} -> "
        f"{result.cost_final:.4g} m^2",
        f"{'parameter':20s} {'initial':>14s} {'calibrated':>14s} {'1-sigma':>12s}",
    ]
    for name, value in result.parameters.items():
        sd = result.uncertainty.get(name)
        if sd is None and value == result.initial[name]:
            lines.append(f"{name:20s} {display(name, value):>14s} {'(fixed)':>14s}")
            continue
        lines.append(
            f"{name:20s} {display(name, result.initial[name]):>14s} "
            f"{display(name, value):>14s} {display(name, sd):>12s}"
        )
    if not result.observable:
        lines.append(f"NOT OBSERVABLE: {', '.join(result.unobservable)}")
    lines += [f"warning: {w}" for w in result.warnings]
    return "\n".join(lines)


def _laser_chain(details: dict, extrinsic: np.ndarray, odo_keys: np.ndarray) -> np.ndarray:
    """Robot poses at key instants chained from laser motions (odometry fills gaps)."""
    n = len(odo_keys)
    by_pair = {(int(i), int(j)): k for k, (i, j) in enumerate(details["pairs"])}
    robot_motion = conjugate(extrinsic, details["laser_motion"])
    poses = [odo_keys[0]]
    for j in range(1, n):
        k = by_pair.get((j - 1, j))
        if k is not None and details["inliers"][k]:
            step = robot_motion[k]
        else:
            step = relative(odo_keys[j - 1], odo_keys[j])
        poses.append(compose(poses[-1], step))
    return np.array(poses)


def write_plots(result: Result, directory: str | Path) -> list[Path]:
    """trajectories.png, residuals.png, cost.png in ``directory``; returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    d = result.details
    odometry = d["odometry"]
    paths = []

    fig, axes = plt.subplots(1, 2, figsize=(12, 6))
    for ax, (title, p) in zip(
        axes, (("before", result.initial), ("after", result.parameters)), strict=True
    ):
        x = np.array([p["laser_x"], p["laser_y"], p["laser_yaw"]])
        full = odometry.sample_poses(p)
        keys = odometry.poses_at(d["key_times"] - p["time_offset"], p)
        laser = _laser_chain(d, x, keys)
        ax.plot(full[:, 0], full[:, 1], "-", lw=1, label="wheel odometry")
        ax.plot(laser[:, 0], laser[:, 1], ".-", ms=3, lw=0.8, label="laser (scan matching)")
        ax.set_title(f"{title} calibration")
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.legend()
    fig.tight_layout()
    paths.append(directory / "trajectories.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    inl = d["inliers"]
    idx = np.arange(len(inl))
    for err, label in ((d["errors_before"], "before"), (d["errors_after"], "after")):
        axes[0].plot(idx, np.hypot(err[:, 0], err[:, 1]) * 1e3, ".-", ms=3, lw=0.6, label=label)
        axes[1].plot(idx, np.degrees(err[:, 2]), ".-", ms=3, lw=0.6, label=label)
    after = d["errors_after"]
    axes[0].plot(idx[~inl], np.hypot(after[~inl, 0], after[~inl, 1]) * 1e3, "rx", label="outlier")
    axes[0].set_ylabel("position error [mm]")
    axes[0].set_yscale("log")
    axes[1].set_ylabel("heading error [deg]")
    axes[1].set_xlabel("pair")
    axes[0].legend()
    fig.tight_layout()
    paths.append(directory / "residuals.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(8, 4))
    ax.semilogy(d["history"])
    ax.set_xlabel("evaluation")
    ax.set_ylabel("best cost (whitened)")
    ax.set_title("cost along the optimisation (DIRECT, then polish)")
    fig.tight_layout()
    paths.append(directory / "cost.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    return paths
