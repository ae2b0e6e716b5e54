"""`selfcal init`: a complete commented robot file for every model, as a process; it loads,
its sections load once uncommented, it never overwrites, bad input exits 2."""

from __future__ import annotations

import math
import re

import pytest

from agent.robotfile import load_robot
from contract.params import MODELS
from tests.test_new_user import selfcal


@pytest.mark.parametrize("model", sorted(MODELS))
def test_every_model_loads_with_every_parameter(model, tmp_path):
    out = tmp_path / "robot.toml"
    proc = selfcal("init", "--model", model, "--output", out, "--id", "r-1")
    assert proc.returncode == 0, proc.stderr
    assert "selfcal doctor" in proc.stdout
    spec = load_robot(out)
    assert spec.model == model and spec.robot_id == "r-1" and spec.warnings == []
    params = MODELS[model]
    assert set(spec.joints) == set(params.joint_roles)
    text = out.read_text()
    for info in params.all_parameters():
        key = f"{info.name}_deg" if info.angle else info.name
        assert re.search(rf"^(# )?{key} +=", text, re.M), key  # every key, unit in words
        if info.default is None:  # required ones are set, their box from the table
            assert spec.initial[info.name] is not None
            if spec.bounds.get(info.name):
                assert spec.bounds[info.name] == pytest.approx(info.bound, rel=1e-5)
    # The NAV350's time offset estimated in a box of about 0.1 s.
    assert spec.bounds["time_offset"] == pytest.approx(0.1)
    assert "time_offset" in spec.estimated
    for section in ("[nav350]", "[can]", "[agent]", "[zenoh]", "[agent.detector]"):
        assert f"# {section}" in text


def _uncomment(text: str, sections: tuple[str, ...]) -> str:
    """Uncomment the commented sections named (their header and key lines)."""
    out, on = [], False
    for line in text.splitlines():
        m = re.match(r"# \[([a-z0-9_.]+)\]", line)
        if m:
            on = m.group(1) in sections
        if on and line.startswith("# ") and "dbc =" not in line:
            line = line[2:]
        out.append(line)
    return "\n".join(out) + "\n"


@pytest.mark.parametrize("model", ["tricycle", "differential", "mecanum"])
def test_commented_sections_load_when_uncommented(model, tmp_path):
    out = tmp_path / "robot.toml"
    assert selfcal("init", "--model", model, "--output", out).returncode == 0
    roles = tuple(f"can.joints.{r}" for r in MODELS[model].joint_roles)
    sections = ("nav350", "can", "can.wheel", "can.steering", "agent.detector",
                "agent.gates", "zenoh", *roles)
    full = tmp_path / "full.toml"
    full.write_text(_uncomment(out.read_text(), sections))
    spec = load_robot(full)
    assert spec.nav350 is not None and spec.nav350.host == "192.168.1.10"
    assert spec.can is not None
    assert spec.agent.detector.min_turns == 1.0


def test_values_come_from_the_tables(tmp_path):
    """Not a second copy: the degrees shown are the table's radians converted."""
    out = tmp_path / "robot.toml"
    selfcal("init", "--model", "tricycle", "--output", out)
    spec = load_robot(out)
    box = MODELS["tricycle"].parameters[2]
    assert box.name == "steering_offset"
    assert spec.bounds["steering_offset"] == pytest.approx(box.bound)
    assert math.degrees(spec.bounds["steering_offset"]) == pytest.approx(2.5)


def test_refuses_to_overwrite(tmp_path):
    out = tmp_path / "robot.toml"
    out.write_text("mine\n")
    proc = selfcal("init", "--model", "tricycle", "--output", out)
    assert proc.returncode == 2 and "never overwrites" in proc.stderr
    assert out.read_text() == "mine\n"


@pytest.mark.parametrize(
    ("args", "phrase"),
    [
        (["--model", "hovercraft"], "invalid choice"),
        ([], "--model"),
        (["--model", "tricycle", "--output", "/proc/robot.toml"], "/proc/robot.toml"),
        (["--model", "tricycle", "--id", 'a"b'], "--id"),
    ],
)
def test_bad_input_exits_2(tmp_path, args, phrase):
    proc = selfcal("init", *args, "--output", tmp_path / "x.toml") if "--output" not in args \
        else selfcal("init", *args)
    assert proc.returncode == 2, proc.stderr
    assert phrase in proc.stderr and "Traceback" not in proc.stderr
