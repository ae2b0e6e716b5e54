"""The PNG plots of a calibration: trajectories, per-pair errors, the cost history.

matplotlib's object API (a ``Figure`` on its own Agg canvas): no pyplot, no backend to
choose, nothing global. The text summary is ``calib.summary``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from calib.calibrate import Details, Result
from contract.files import atomic_path
from contract.params import joint_clock, laser_pose
from contract.se2 import compose, conjugate, relative


def _figure(figsize: tuple[float, float]) -> Figure:
    """A figure on its own Agg canvas (PNG; nothing of pyplot's global state)."""
    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    return fig


def _details(result: Result) -> Details:
    """The result's plot data; a result built without them (e.g. from JSON) has none."""
    if result.details is None:
        raise ValueError("this result carries no plot data (details)")
    return result.details


def _laser_chain(details: Details, extrinsic: np.ndarray, odo_keys: np.ndarray) -> np.ndarray:
    """Robot poses at key instants chained from laser motions (odometry fills gaps)."""
    n = len(odo_keys)
    by_pair = {(int(i), int(j)): k for k, (i, j) in enumerate(details.pairs)}
    robot_motion = conjugate(extrinsic, details.laser_motion)
    poses = [odo_keys[0]]
    for j in range(1, n):
        k = by_pair.get((j - 1, j))
        if k is not None and details.inliers[k]:
            step = robot_motion[k]
        else:
            step = relative(odo_keys[j - 1], odo_keys[j])
        poses.append(compose(poses[-1], step))
    return np.array(poses)


def _fig_extent(panels: list[list[np.ndarray]]) -> tuple[float, float]:
    """Width and height (m) of everything the trajectory panels draw."""
    xy = np.vstack([a[:, :2] for panel in panels for a in panel])
    span = np.ptp(xy, axis=0)
    return max(float(span[0]), 1e-3), max(float(span[1]), 1e-3)


def trajectory_figure(result: Result) -> Figure:
    """Odometry against the laser's chained motions, before and after calibration.

    The panels sit side by side or, for a long thin drive, one above the other, each
    fitted to the data; the legend is the figure's, below the panels, off the data.
    """
    d = _details(result)
    odometry = d.odometry
    panels = []
    for p in (result.initial, result.parameters):
        x = np.array(laser_pose(p))
        full = odometry.sample_poses(p)
        keys = odometry.poses_at(joint_clock(d.key_times, p), p)
        panels.append([full, _laser_chain(d, x, keys)])
    width, height = _fig_extent(panels)
    ratio = width / height
    if ratio > 1.6:  # long and thin: panels stacked, each as wide as the figure
        rows, cols = 2, 1
        figsize = (12.0, float(np.clip(2 * 11.0 / ratio + 1.5, 4.0, 10.0)))
    else:
        rows, cols = 1, 2
        figsize = (12.0, float(np.clip(5.5 / ratio + 1.5, 4.0, 10.0)))
    fig = _figure(figsize)
    axes = fig.subplots(rows, cols)
    for ax, title, (full, laser) in zip(axes, ("before", "after"), panels, strict=True):
        ax.plot(full[:, 0], full[:, 1], "-", lw=1, label="wheel odometry")
        ax.plot(laser[:, 0], laser[:, 1], ".-", ms=3, lw=0.8, label="laser (scan matching)")
        ax.set_title(f"{title} calibration")
        ax.set_aspect("equal", adjustable="datalim")
        ax.margins(0.03)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), frameon=False)
    fig.tight_layout(rect=(0.0, 0.06, 1.0, 1.0))
    return fig


def residuals_figure(result: Result) -> Figure:
    """Per-pair position and heading errors before and after; the legend above the plots."""
    d = _details(result)
    fig = _figure((10, 6.5))
    axes = fig.subplots(2, 1, sharex=True)
    inl = d.inliers
    idx = np.arange(len(inl))
    for err, label in ((d.errors_before, "before"), (d.errors_after, "after")):
        axes[0].plot(idx, np.hypot(err[:, 0], err[:, 1]) * 1e3, ".-", ms=3, lw=0.6, label=label)
        axes[1].plot(idx, np.degrees(err[:, 2]), ".-", ms=3, lw=0.6, label=label)
    after = d.errors_after
    axes[0].plot(idx[~inl], np.hypot(after[~inl, 0], after[~inl, 1]) * 1e3, "rx", label="outlier")
    axes[0].set_ylabel("position error [mm]")
    axes[0].set_yscale("log")
    axes[1].set_ylabel("heading error [deg]")
    axes[1].set_xlabel("pair")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="upper center", ncol=len(labels), frameon=False)
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 0.94))
    return fig


def evaluation_costs(result: Result) -> np.ndarray:
    """The summary's cost (m^2, the final inlier pairs) at every evaluated point, in order."""
    d = _details(result)
    points, box, cost = d.evaluated, d.box, d.inlier_cost
    if points is None or box is None or cost is None or not len(points):
        return np.array([])
    return np.array([cost.position_cost(box.params(x)) for x in points])


def cost_figure(result: Result) -> Figure:
    """The whole optimisation (every pass and stage) in the summary's units, m^2."""
    costs = evaluation_costs(result)
    fig = _figure((9, 4.5))
    ax = fig.subplots()
    evals = np.arange(1, len(costs) + 1)
    if len(costs):
        ax.semilogy(evals, costs, ".", ms=2, alpha=0.35, color="0.5", label="each evaluation")
        ax.semilogy(evals, np.minimum.accumulate(costs), "-", lw=1.2, label="lowest so far")
    ax.axhline(result.cost_initial, ls="--", lw=0.8, color="C3",
               label=f"initial {result.cost_initial:.4g} m^2")
    ax.axhline(result.cost_final, ls="--", lw=0.8, color="C2",
               label=f"calibrated {result.cost_final:.4g} m^2")
    for name, start in _details(result).stages:
        ax.axvline(start + 1, color="0.8", lw=0.8)
        ax.annotate(name, (start + 1, 1.0), xycoords=("data", "axes fraction"),
                    xytext=(2, -2), textcoords="offset points", va="top", fontsize=7,
                    rotation=90)
    ax.set_xlim(0, max(len(costs), result.evaluations, 1) + 1)
    ax.set_xlabel(f"evaluation (of {len(costs)})")
    ax.set_ylabel("sum of squared position errors [m^2]")
    ax.set_title("cost along the whole optimisation (the summary's cost, final inlier pairs)")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    fig.tight_layout()
    return fig


def _save(fig: Figure, path: Path) -> None:
    """Save as PNG atomically (``contract.files.atomic_path``)."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")


def write_plots(result: Result, directory: str | Path) -> list[Path]:
    """trajectories.png, residuals.png, cost.png in ``directory``; returns their paths.
    Several lasers: residuals.png and cost.png (their pairs one laser after the other; no
    trajectories yet)."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    paths = []
    figures = [
        ("trajectories.png", trajectory_figure),
        ("residuals.png", residuals_figure),
        ("cost.png", cost_figure),
    ]
    for name, make in figures[1:] if result.lasers else figures:
        paths.append(directory / name)
        _save(make(result), paths[-1])
    return paths
