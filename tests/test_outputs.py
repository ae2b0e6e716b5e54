"""Reusable output pieces: checked and atomic files, exports, progress lines, report plots,
and a calibration whose output fails after the work (the result is kept)."""

from __future__ import annotations

import copy
import io
import json
import math
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml

from agent.exports import (
    calibration_toml,
    degree_keys,
    ros_params_yaml,
    tf_static,
    urdf_snippet,
)
from agent.outputs import (
    OutputError,
    atomic_path,
    atomic_write,
    check_directory,
    check_file,
    write_with_fallback,
)
from agent.progress import LineProgress, TerminalProgress
from agent.robotfile import load_robot, parse_robot

# --- outputs -------------------------------------------------------------------------


def test_check_file_accepts_new_paths_and_creates_nothing(tmp_path):
    check_file(tmp_path / "a" / "b" / "r.json")
    check_directory(tmp_path / "rep" / "deep")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("make", "phrase"),
    [
        (lambda t: t / "f" / "r.json", "not a directory"),
        (lambda t: t / "f" / "x" / "r.json", "is a file"),
        (lambda t: t, "is a directory"),
        (lambda t: Path("/proc/r.json"), "cannot write"),
    ],
)
def test_check_file_names_the_path(tmp_path, make, phrase):
    (tmp_path / "f").write_text("x")
    path = make(tmp_path)
    with pytest.raises(OutputError, match=phrase) as info:
        check_file(path)
    assert str(path) in str(info.value)


def test_check_directory_rejects_a_file(tmp_path):
    (tmp_path / "f").write_text("x")
    with pytest.raises(OutputError, match="not a directory"):
        check_directory(tmp_path / "f")


def test_atomic_write_never_leaves_half_a_file(tmp_path):
    target = tmp_path / "r.json"
    atomic_write(target, "old\n")
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half of the new")
        raise RuntimeError("crash while writing")
    assert target.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["r.json"]  # no temporary left
    atomic_write(target, "new\n")
    assert target.read_text() == "new\n"


def test_write_with_fallback_keeps_the_data(tmp_path):
    (tmp_path / "f").write_text("x")
    where, error = write_with_fallback(tmp_path / "f" / "r.json", '{"a": 1}')
    assert error and "f/r.json" in error
    assert where is not None and where.name == "r.json" and where.read_text() == '{"a": 1}'
    where, error = write_with_fallback(tmp_path / "ok.json", "1")
    assert error is None and where == tmp_path / "ok.json"


# --- exports -------------------------------------------------------------------------


PARAMS = {
    "wheel_diameter": 0.1513913343190424,
    "wheelbase": 0.593,
    "steering_offset": -0.98280592,
    "steering_scale": 1.0,
    "laser_x": 0.1985,
    "laser_y": -1e-05,
    "laser_yaw": -0.0071323,
    "time_offset": 3e-20,
}


def test_ros_params_round_trip_through_pyyaml():
    text = ros_params_yaml(PARAMS, node="/selfcal/odometry")
    assert yaml.safe_load(text) == {"/selfcal/odometry": {"ros__parameters": PARAMS}}
    assert yaml.safe_load(ros_params_yaml({})) == {"/**": {"ros__parameters": {}}}


@pytest.mark.parametrize("value", [0.0, 1.0, -1e-05, 3e20, 1.5e-300, 123456789.0, -0.25])
def test_ros_params_floats_stay_floats_in_yaml_1_1(value):
    """A YAML 1.1 reader (ROS 2's) takes ``1e-05`` for a string: every float has a '.'."""
    text = ros_params_yaml({"p": value})
    loaded = yaml.safe_load(text)["/**"]["ros__parameters"]["p"]
    assert isinstance(loaded, float) and loaded == value
    assert "." in text.splitlines()[-1]


def test_calibration_toml_reads_back_as_the_robot_file(sample_data):
    robot = sample_data / "sample_tricycle.robot.toml"
    spec = load_robot(robot)
    doc = tomllib.loads(robot.read_text())
    text = calibration_toml(PARAMS | {"unknown": 1.0}, spec, degree_keys(doc))
    table = tomllib.loads(text)["initial"]
    assert "steering_offset_deg" in table and "laser_yaw_deg" in table  # as the file has it
    assert "unknown" not in table
    doc["initial"] = table
    again = parse_robot(doc)
    for name, value in PARAMS.items():
        assert again.initial[name] == pytest.approx(value, rel=1e-12, abs=1e-15)
    radians = tomllib.loads(calibration_toml(PARAMS, spec, in_degrees=()))["initial"]
    assert radians["steering_offset"] == PARAMS["steering_offset"]


def test_laser_pose_exports():
    urdf = urdf_snippet(PARAMS, "base_link", "nav350")
    assert '<child link="nav350"/>' in urdf and repr(PARAMS["laser_yaw"]) in urdf
    msg = tf_static(PARAMS, "base_link", "nav350", stamp_ns=1_700_000_000_123_456_789)
    tf = msg["transforms"][0]
    assert tf["header"]["stamp"] == {"sec": 1_700_000_000, "nanosec": 123_456_789}
    q = tf["transform"]["rotation"]
    assert math.isclose(q["z"] ** 2 + q["w"] ** 2, 1.0)
    assert math.isclose(2 * math.atan2(q["z"], q["w"]), PARAMS["laser_yaw"])
    with pytest.raises(KeyError, match="laser_x"):
        urdf_snippet({"laser_y": 0.0, "laser_yaw": 0.0})


# --- progress ------------------------------------------------------------------------


def test_line_progress_is_rate_limited_and_reports_completion():
    now = [0.0]
    out = io.StringIO()
    progress = LineProgress(out, interval=2.0, clock=lambda: now[0])
    for k in range(1, 72):
        now[0] = k * 0.1
        progress("match", k, 71)
    lines = out.getvalue().splitlines()
    assert lines[0].startswith("match 1/71") and lines[-1].startswith("match 71/71")
    assert 3 <= len(lines) <= 6  # 7.1 s at one line per 2 s, plus the last
    assert lines[-1].endswith("(7.0 s)")
    now[0] = 100.0
    progress("match", 1, 71)  # a second pass restarts the stage's clock
    assert out.getvalue().splitlines()[-1] == "match 1/71 (0.0 s)"


def test_terminal_progress_off_a_terminal_prints_lines(capsys):
    progress = TerminalProgress(tty=False, interval=0.0)
    progress("optimise", 200, 3000)
    progress.close()
    assert "optimise 200/3000" in capsys.readouterr().err


# --- one calibration of a short simulated drive, in process --------------------------


@pytest.fixture(scope="module")
def short_run(sim_logs, tmp_path_factory):
    """Paths and the Result of one calibration of a short simulated drive."""
    from calib.calibrate import calibrate
    from contract.log import load_log
    from drivers.sim.manoeuvre import Spiral

    paths = sim_logs(model="tricycle", seed=5, people=0, spiral=Spiral(turns=0.5))
    spec = load_robot(paths["robot"])
    return paths, calibrate(load_log(paths["log"], spec), spec)


def _data_in_box(ax, bbox) -> int:
    """How many plotted data points of ``ax`` fall inside the display box ``bbox``."""
    inside = 0
    for line in ax.get_lines():
        if line.get_transform() is not ax.transData:
            continue  # axhline/axvline: reference lines, not data
        xy = ax.transData.transform(np.column_stack(line.get_data()))
        inside += int(bbox.count_contains(xy[np.all(np.isfinite(xy), axis=1)]))
    return inside


@pytest.mark.parametrize("figure", ["trajectory_figure", "residuals_figure", "cost_figure"])
def test_legends_stay_off_the_data(short_run, figure):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from calib import report

    fig = getattr(report, figure)(short_run[1])
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    legends = fig.legends + [ax.get_legend() for ax in fig.axes if ax.get_legend()]
    assert legends
    for legend in legends:
        box = legend.get_window_extent(renderer)
        for ax in fig.axes:
            assert _data_in_box(ax, box) == 0, (figure, ax.get_title())
    plt.close(fig)


def test_long_straight_drive_fills_its_axes(short_run):
    """A 20 m x 0.3 m drive: panels stacked, the data spanning most of each axes' width."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from calib import report

    result = copy.copy(short_run[1])
    odometry = result.details.odometry

    t0, t1 = odometry.times[0], odometry.times[-1]

    def straight(t):
        x = 20.0 * (np.asarray(t) - t0) / (t1 - t0)
        return np.column_stack((x, 0.3 * np.sin(x / 3), np.zeros_like(x)))

    class Straight:
        def sample_poses(self, params):
            return straight(np.linspace(t0, t1, 200))

        def poses_at(self, t, params):
            return straight(t)

    inliers = np.zeros_like(result.details.inliers)  # laser chain = odometry's keys
    result.details = replace(result.details, odometry=Straight(), inliers=inliers)
    fig = report.trajectory_figure(result)
    fig.canvas.draw()
    assert len(fig.axes) == 2
    top, bottom = fig.axes
    assert top.get_position().y0 > bottom.get_position().y1  # one above the other
    for ax in fig.axes:
        line = ax.get_lines()[0]
        xs = line.get_xdata()
        lo, hi = ax.get_xlim()
        assert (xs.max() - xs.min()) / (hi - lo) > 0.8
        width = ax.get_window_extent().width / fig.bbox.width
        assert width > 0.8
    plt.close(fig)


def test_cost_plot_is_the_whole_optimisation_in_summary_units(short_run):
    from calib import report

    result = short_run[1]
    costs = report.evaluation_costs(result)
    assert len(costs) == result.evaluations  # every evaluation, both passes
    assert costs[0] == pytest.approx(result.cost_initial, rel=1e-9)  # starts at the guess
    assert costs[-1] == pytest.approx(result.cost_final, rel=1e-6)  # the last polish ends there
    stages = [name for name, _ in result.details.stages]
    assert stages[0] == "pass 1: local start" and stages[-1].startswith("pass 2")
    fig = report.cost_figure(result)
    assert fig.axes[0].get_xlim()[1] >= result.evaluations
    assert "m^2" in fig.axes[0].get_ylabel()


def test_output_failing_after_the_work_keeps_the_result(short_run, tmp_path, monkeypatch, capsys):
    """The output breaks between the check and the write: a message, exit 4, result kept."""
    from agent.cli import main
    from agent.commands import calibrate as command

    paths, result = short_run
    monkeypatch.setattr(command, "check_outputs", lambda args: None)
    monkeypatch.setattr(  # the command imports the engine when it runs
        "calib.calibrate.calibrate", lambda *a, **k: copy.deepcopy(result)
    )
    (tmp_path / "f").write_text("x")
    code = main(
        ["calibrate", str(paths["log"]), "--robot", str(paths["robot"]),
         "--output", str(tmp_path / "f" / "r.json"), "--report", str(tmp_path / "f" / "rep"),
         "--quiet"]
    )
    assert code == 4
    err = capsys.readouterr().err
    assert "cannot write" in err and "the result is in" in err and "plots" in err
    kept = Path(err.split("the result is in ")[1].split()[0])
    doc = json.loads(kept.read_text())
    assert doc["parameters"] == result.parameters and "provenance" in doc


def test_summary_comes_before_the_files(short_run, tmp_path, monkeypatch, capsys):
    from agent.cli import main
    from agent.commands import calibrate as command

    paths, result = short_run
    order = []
    monkeypatch.setattr(  # the command imports the engine when it runs
        "calib.calibrate.calibrate", lambda *a, **k: copy.deepcopy(result)
    )
    real_save = command.save
    monkeypatch.setattr(
        command, "save", lambda *a: (order.append(capsys.readouterr().out), real_save(*a))[1]
    )
    out = tmp_path / "r.json"
    assert main(["calibrate", str(paths["log"]), "--robot", str(paths["robot"]),
                 "--output", str(out), "--segment-length", "0.7"]) == 0
    assert "calibrated" in order[0] and out.exists()
    assert json.loads(out.read_text())["provenance"]["settings"]["segment_length"] == 0.7
