"""`selfcal calibrate` end to end: result file, summary, plots and exit codes."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from agent.cli import main
from drivers.sim.truth import load_truth


def test_calibrate_sample_writes_result_and_report(sample_data, tmp_path, capsys):
    out = tmp_path / "result.json"
    code = main(
        [
            "calibrate",
            str(sample_data / "sample_tricycle.mcap"),
            "--robot",
            str(sample_data / "sample_tricycle.robot.toml"),
            "--output",
            str(out),
            "--report",
            str(tmp_path / "report"),
        ]
    )
    assert code == 0
    result = json.loads(out.read_text())
    expected = {"wheel_diameter", "wheelbase", "steering_offset", "steering_scale"}
    expected |= {"laser_x", "laser_y", "laser_yaw", "time_offset"}
    assert set(result["parameters"]) == expected
    assert set(result["uncertainty"]) == expected and result["uncertainty"]["time_offset"] is None
    assert result["cost"]["final"] < result["cost"]["initial"]
    assert result["observable"] is True and result["pairs"] > 50
    assert result["evaluations"] > 50  # local solve from the box centre; DIRECT if poor
    timing = result["timing"]
    assert set(timing) == {"read_s", "match_s", "optimise_s"}
    assert result["elapsed_s"] >= sum(timing.values()) > 0
    truth = load_truth(sample_data / "sample_tricycle.truth.json")
    # radians in the file (the robot file and the summary speak degrees)
    assert abs(result["parameters"]["steering_offset"] - truth["steering_offset"]) < 1e-3
    for png in ("trajectories.png", "residuals.png", "cost.png"):
        assert (tmp_path / "report" / png).stat().st_size > 10_000
    text = capsys.readouterr().out
    assert "deg" in text and "mm" in text and "->" in text


def calibrate_cli(log, robot, out) -> int:
    return main(["calibrate", str(log), "--robot", str(robot), "--output", str(out)])


def edited_robot(sample_data, tmp_path, old: str, new: str):
    """The sample tricycle's robot file with one edit, written to tmp_path."""
    text = (sample_data / "sample_tricycle.robot.toml").read_text()
    assert old in text
    robot = tmp_path / "r.toml"
    robot.write_text(text.replace(old, new))
    return robot


def test_bad_robot_file_exit_2_names_the_key(sample_data, tmp_path, capsys):
    robot = edited_robot(sample_data, tmp_path, "wheelbase =", "wheelbse =")
    out = tmp_path / "o.json"
    assert calibrate_cli(sample_data / "sample_tricycle.mcap", robot, out) == 2
    assert "wheelbse" in capsys.readouterr().err
    assert not out.exists()


def test_wrong_joint_names_exit_2(sample_data, tmp_path, capsys):
    robot = edited_robot(sample_data, tmp_path, '"front_wheel"', '"drive_wheel"')
    out = tmp_path / "o.json"
    assert calibrate_cli(sample_data / "sample_tricycle.mcap", robot, out) == 2
    assert "drive_wheel" in capsys.readouterr().err


def test_unreadable_log_exit_2(sample_data, tmp_path, capsys):
    log = tmp_path / "x.mcap"
    log.write_bytes(b"garbage")
    robot = sample_data / "sample_tricycle.robot.toml"
    assert calibrate_cli(log, robot, tmp_path / "o.json") == 2
    assert "x.mcap" in capsys.readouterr().err


def test_straight_line_exit_3_says_what_to_drive(sim_logs, tmp_path, capsys):
    from drivers.sim.manoeuvre import Spiral

    paths = sim_logs(model="differential", seed=31, spiral=Spiral(straight=True, turns=0.3))
    out = tmp_path / "o.json"
    code = main(
        [
            "calibrate",
            str(paths["log"]),
            "--robot",
            str(paths["robot"]),
            "--output",
            str(out),
            "--quiet",
        ]
    )
    assert code == 3
    err = capsys.readouterr().err
    assert "unobservable" in err and "wheel_separation" in err and "turn" in err
    assert json.loads(out.read_text())["observable"] is False


@pytest.mark.parametrize("args", [["--help"], ["calibrate", "--help"]])
def test_console_script_runs(args):
    proc = subprocess.run(
        [sys.executable, "-m", "agent.cli", *args], capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 0 and "selfcal" in proc.stdout
