"""`selfcal simulate --lasers corners` then `selfcal calibrate`: two lasers end to end, one
frame per laser in every export."""

from __future__ import annotations

import json
import math
import tomllib

import pytest
import yaml

from agent.cli import main

# Module-scoped fixtures that calibrate or simulate: on one xdist worker, made once
pytestmark = pytest.mark.xdist_group("test_lasers_cli")


@pytest.fixture(scope="module")
def corners(tmp_path_factory):
    out = tmp_path_factory.mktemp("lasers")
    code = main(["simulate", "--lasers", "corners", "--rear-open-beams", "12", "--seed", "5",
                 "--people", "0", "--output-dir", str(out), "--name", "twin"])
    assert code == 0
    return out


def test_simulate_writes_a_robot_file_with_two_lasers(corners):
    doc = tomllib.loads((corners / "twin.robot.toml").read_text())
    assert doc["lasers"]["front"] == {"topic": "/scan_front", "frame_id": "laser_front"}
    assert doc["initial"]["rear"]["laser_yaw_deg"] == pytest.approx(-135.0)
    assert "scan" not in doc["topics"]


def test_simulate_rejects_blocked_view_without_corners(tmp_path, capsys):
    code = main(["simulate", "--rear-open-beams", "10", "--output-dir", str(tmp_path)])
    assert code == 2
    assert "--rear-open-beams needs --lasers corners" in capsys.readouterr().err


def test_calibrate_two_lasers_exports_a_frame_each(corners, tmp_path, capsys):
    out = tmp_path / "result.json"
    files = {k: tmp_path / f"x.{k}" for k in ("urdf", "tf", "toml", "yaml")}
    code = main(["calibrate", str(corners / "twin.mcap"), "--robot",
                 str(corners / "twin.robot.toml"), "--output", str(out), "--quiet",
                 "--urdf-snippet", str(files["urdf"]), "--tf-static", str(files["tf"]),
                 "--calibration-toml", str(files["toml"]), "--ros-params", str(files["yaml"]),
                 "--report", str(tmp_path / "report")])
    assert code == 0, capsys.readouterr().err
    result = json.loads(out.read_text())
    truth = json.loads((corners / "twin.truth.json").read_text())["true"]
    assert abs(result["parameters"]["front.laser_yaw"] - truth["front.laser_yaw"]) < math.radians(
        0.1
    )
    assert result["lasers"]["rear"]["observable"] is False
    assert "rear.laser_x" in result["unobservable"]
    urdf = files["urdf"].read_text()
    assert urdf.count("<joint ") == 2 and 'child link="laser_rear"' in urdf
    tf = json.loads(files["tf"].read_text())["transforms"]
    assert [t["child_frame_id"] for t in tf] == ["laser_front", "laser_rear"]
    front = result["parameters"]["front.laser_yaw"]
    assert tf[0]["transform"]["rotation"]["z"] == pytest.approx(math.sin(0.5 * front))
    toml = tomllib.loads(files["toml"].read_text())["initial"]
    assert toml["front"]["laser_yaw_deg"] == pytest.approx(math.degrees(front))
    assert sorted(p.name for p in (tmp_path / "report").iterdir()) == [
        "cost.png", "residuals.png"]
    params = yaml.safe_load(files["yaml"].read_text())["/**"]["ros__parameters"]
    assert params["front.laser_x"] == pytest.approx(result["parameters"]["front.laser_x"])
