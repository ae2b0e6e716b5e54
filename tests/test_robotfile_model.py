"""The robot-file model: every section checked at load, exact messages, paths, warnings."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from agent.robotfile import RobotFileError, load_robot
from drivers.can.config import DIFFERENTIAL_DBC, REFERENCE_DBC
from drivers.sim.simulate import reference_robot_toml

ROOT = Path(__file__).resolve().parents[1]
# The sample robots' files (drivers.sim.samples writes these for its logs).
TRI = reference_robot_toml("tricycle", "sample_tricycle")
DIFF = reference_robot_toml("differential", "sample_differential")
DIFF_CAN = f"""
[can]
interface = "virtual"
channel = "x"
dbc = "{DIFFERENTIAL_DBC}"
[can.joints.left]
kind = "counter"
message = "LeftTPDO1"
signal = "PositionActual"
counts_per_rev = 163840
[can.joints.right]
kind = "counter"
message = "RightTPDO1"
signal = "PositionActual"
counts_per_rev = 163840
"""
MAX_SIGMA_KNOWN = (
    "['wheel_diameter', 'wheelbase', 'steering_offset_deg', 'steering_scale', 'laser_x', "
    "'laser_y', 'laser_yaw_deg', 'time_offset']"
)
GENERAL_JOINT = '(a table with kind = "counter" or "angle", message, signal, ...)'

# (base file, text appended, the exact problems; {dir} is the robot file's folder)
BAD = [
    # unknown keys, at every level
    (TRI, "[robot.x]\n", ["[robot] unknown key 'x'; known: ['id', 'model']"]),
    (
        TRI,
        "[can.wheel]\ncounts = 1\n",
        [
            "[can.wheel] unknown key 'counts'; known: "
            "['counter_bits', 'counts_per_rev', 'gear_ratio', 'message', 'signal']"
        ],
    ),
    (
        DIFF,
        DIFF_CAN + "gear = 2\n",
        [
            "[can.joints.right] unknown key 'gear'; known: "
            "['counter_bits', 'counts_per_rev', 'gear_ratio', 'kind', 'message', 'signal']"
        ],
    ),
    (
        TRI,
        "[agent]\ncolour = 1\n",
        [
            "[agent] unknown key 'colour'; known: ['calibrate_on_startup', 'detector', "
            "'disk_budget_mb', 'flush_s', 'gates', 'log_dir', 'max_request_s', 'segment_s', "
            "'state_dir', 'watch', 'window_margin_s', 'worker_nice', 'worker_timeout_s']"
        ],
    ),
    (
        TRI,
        "[agent.detector]\nmax_sped = 1\n",
        [
            "[agent.detector] unknown key 'max_sped'; known: "
            "['chunk_angle', 'chunk_length', 'max_pause', 'max_radius', 'max_reversal_travel', "
            "'max_speed', 'min_radius', 'min_radius_ratio', 'min_steady_change', 'min_travel', "
            "'min_turns', 'radius_tolerance']"
        ],
    ),
    (
        TRI,
        "[agent.gates.max_sigma]\nbogus = 1\n",
        [
            f"[agent.gates.max_sigma] unknown key 'bogus' for model tricycle; known: "
            f"{MAX_SIGMA_KNOWN}"
        ],
    ),
    (
        TRI,
        "[zenoh]\nlisten_on = []\n",
        [
            "[zenoh] unknown key 'listen_on'; known: "
            "['config', 'connect', 'listen', 'mode', 'multicast_scouting']"
        ],
    ),
    (
        TRI,
        "[calibration]\nsegment_lenght = 1\n",
        [
            "[calibration] unknown key 'segment_lenght'; known: ['cross_laser_matching', "
            "'deskew', 'pairing', 'refine_matches', 'segment_angle', 'segment_length', "
            "'use_heading']"
        ],
    ),
    (
        TRI,
        "[can.joints.left]\nkind = 'counter'\n",
        ["[can.joints] unknown joint role 'left' for model tricycle; known: ['wheel', 'steering']"],
    ),
    (
        TRI,
        "[agents]\n",
        [
            "unknown section [agents]; known: ['agent', 'bounds', 'calibration', 'can', 'initial', "
            "'joints', 'lasers', 'nav350', 'robot', 'topics', 'zenoh']"
        ],
    ),
    # wrong types
    (TRI, "[agent]\nworker_nice = 1.5\n", ["[agent] worker_nice must be an integer, got 1.5"]),
    (TRI, "[agent]\nflush_s = true\n", ["[agent] flush_s must be a number, got True"]),
    (
        TRI,
        '[agent]\ncalibrate_on_startup = "yes"\n',
        ["[agent] calibrate_on_startup must be true or false, got 'yes'"],
    ),
    (
        TRI,
        '[zenoh]\nlisten = "tcp/127.0.0.1:7447"\n',
        ["[zenoh] listen must be a list of non-empty strings, got 'tcp/127.0.0.1:7447'"],
    ),
    (TRI, '[can]\nmax_skew = "short"\n', ["[can] max_skew must be a number, got 'short'"]),
    (
        TRI,
        "[can]\nfilters = [1]\n",
        ["[can] filters is passed to python-can and must be a plain value, got [1]"],
    ),
    (TRI, '[can]\nwheel = "x"\n', ["[can.wheel] must be a table, got 'x'"]),
    (
        TRI,
        '[nav350]\nhost = "h"\nport = "2111"\n',
        ["[nav350] port must be an integer, got '2111'"],
    ),
    # negative sizes and ranges
    (TRI, "[can.wheel]\ncounts_per_rev = 0\n", ["[can.wheel] counts_per_rev must be > 0, got 0"]),
    (
        DIFF,
        DIFF_CAN.replace("counts_per_rev = 163840\n", "counts_per_rev = -4096\n", 1),
        ["[can.joints.left] counts_per_rev must be > 0, got -4096"],
    ),
    (TRI, "[agent]\ndisk_budget_mb = -1\n", ["[agent] disk_budget_mb must be > 0, got -1"]),
    (TRI, "[agent]\nworker_nice = 25\n", ["[agent] worker_nice must be in 0..19, got 25"]),
    (TRI, "[agent]\nwindow_margin_s = -1\n", ["[agent] window_margin_s must be >= 0, got -1"]),
    (
        TRI,
        "[agent.gates.max_sigma]\nwheel_diameter = -0.001\n",
        ["[agent.gates.max_sigma] wheel_diameter must be > 0, got -0.001"],
    ),
    (TRI, "[can]\nmax_age = -1\n", ["[can] max_age must be > 0, got -1"]),
    # missing required keys
    (
        DIFF,
        '[can]\ninterface = "virtual"\n',
        [
            f"[can.joints] left is required for model differential {GENERAL_JOINT}",
            f"[can.joints] right is required for model differential {GENERAL_JOINT}",
        ],
    ),
    (
        DIFF,
        DIFF_CAN.replace("counts_per_rev = 163840\n", "", 1),
        ["[can.joints.left] counts_per_rev is required (encoder counts per revolution)"],
    ),
    (
        DIFF,
        DIFF_CAN.replace('kind = "counter"\n', "", 1),
        ['[can.joints.left] kind is required ("counter" or "angle")'],
    ),
    (
        TRI,
        "[nav350]\nport = 2111\n",
        ["[nav350] host is required (the sensor's IP address or name)"],
    ),
    (
        DIFF,
        "[can.wheel]\n" + DIFF_CAN.replace("[can]\n", ""),
        [
            "[can.wheel] is the tricycle's wheel; model differential reads [can.joints.<role>] "
            "for roles ['left', 'right']"
        ],
    ),
    # bad values and paths
    (TRI, '[can]\ndbc = "nope.dbc"\n', ["[can] dbc 'nope.dbc': no such file {dir}/nope.dbc"]),
    (
        TRI,
        '[zenoh]\nconfig = "zenoh.json5"\n',
        ["[zenoh] config 'zenoh.json5': no such file {dir}/zenoh.json5"],
    ),
    (
        TRI,
        '[zenoh]\nconnect = ["localhost"]\n',
        [
            "[zenoh] connect[0] must look like proto/host:port (e.g. tcp/127.0.0.1:7447), "
            "got 'localhost'"
        ],
    ),
    (
        TRI,
        '[zenoh]\nmode = "server"\n',
        ["[zenoh] mode must be one of ['peer', 'client', 'router'], got 'server'"],
    ),
    (
        TRI,
        '[can]\npolicy = "left"\n',
        ["[can] policy must be one of ['pair', 'wheel', 'steering'], got 'left'"],
    ),
    (
        TRI,
        "[can.wheel]\n[can.joints.wheel]\nkind = 'counter'\n",
        ["[can.joints.wheel] wheel is given twice ([can.wheel] and [can.joints.wheel])"],
    ),
]


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "robot.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(("base", "extra", "expected"), BAD, ids=[b[1][:40] for b in BAD])
def test_each_bad_key_is_named_with_its_full_path(tmp_path, base, extra, expected):
    path = _write(tmp_path, base + extra)
    with pytest.raises(RobotFileError) as info:
        load_robot(path)
    assert info.value.errors == [e.format(dir=tmp_path.resolve()) for e in expected]
    assert str(info.value).startswith(f"{path}: ")


def test_every_problem_is_reported_at_once(tmp_path):
    text = TRI + "[agent]\ndisk_budget_mb = 0\n[zenoh]\nmode = 'x'\n[can.wheel]\ngear_ratio = 0\n"
    with pytest.raises(RobotFileError) as info:
        load_robot(_write(tmp_path, text))
    assert len(info.value.errors) == 3 and "3 problems:" in str(info.value)


def _cli(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run(
        [sys.executable, "-m", "agent.cli", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )


@pytest.mark.parametrize("case", [1, 18, 26, 30])  # unknown key, negative, missing, bad path
@pytest.mark.parametrize("command", ["calibrate", "record"])
def test_cli_exits_2_naming_the_key(tmp_path, sample_data, command, case):
    base, extra, expected = BAD[case]
    robot = _write(tmp_path, base + extra)
    args = ["--robot", str(robot), "--output", str(tmp_path / "out")]
    if command == "calibrate":
        args = [str(sample_data / "sample_tricycle.mcap"), *args]
    done = _cli([command, *args], tmp_path)
    assert done.returncode == 2, done.stderr
    for line in expected:
        assert line.format(dir=tmp_path.resolve()) in done.stderr


def test_relative_dbc_resolves_against_the_robot_file_from_any_directory(tmp_path):
    robot_dir, elsewhere = tmp_path / "robot", tmp_path / "elsewhere"
    robot_dir.mkdir()
    elsewhere.mkdir()
    (robot_dir / "my_robot.dbc").write_text(REFERENCE_DBC.read_text())
    text = TRI + '[can]\ninterface = "virtual"\nchannel = "reldbc"\ndbc = "my_robot.dbc"\n'
    robot = _write(robot_dir, text)
    spec = load_robot(robot)
    assert spec.can is not None and spec.can.dbc == robot_dir.resolve() / "my_robot.dbc"
    done = _cli(
        ["record", "--robot", str(robot), "--output", "x.mcap", "--seconds", "0.3"], elsewhere
    )
    # The DBC was found and loaded from the robot file's folder: the driver opened the bus
    # (nobody sends on it, so record says so with exit 3, not a missing-file exit 2).
    assert done.returncode == 3, done.stderr
    assert "delivered no messages (opens 1)" in done.stderr and "dbc" not in done.stderr
    assert "no such file" not in done.stderr


def test_angles_that_look_like_degrees_warn_and_the_cli_prints_them(tmp_path):
    text = TRI.replace("steering_offset_deg = -56.72", "steering_offset = -56.72")
    text = text.replace("laser_yaw_deg = 0.0", "laser_yaw_deg = 400.0")
    robot = _write(tmp_path, text)
    spec = load_robot(robot)
    assert spec.warnings == [
        "[initial] steering_offset = -56.72 rad is more than a full turn: degrees? "
        "write steering_offset_deg = -56.72",
        "[initial] laser_yaw_deg = 400.0 is more than a full turn",
    ]
    (tmp_path / "plain").mkdir()
    assert load_robot(_write(tmp_path / "plain", TRI)).warnings == []
    done = _cli(["record", "--robot", str(robot), "--output", "x.mcap"], tmp_path)
    assert done.returncode == 2  # no driver configured, but the warnings came first
    assert "warning" in done.stderr and "steering_offset_deg = -56.72" in done.stderr


def test_agent_defaults_and_paths_relative_to_the_robot_file(tmp_path):
    spec = load_robot(_write(tmp_path, TRI))
    a = spec.agent
    assert a.state_dir == Path("/var/lib/selfcal") and a.log_dir == Path("/var/lib/selfcal/logs")
    assert (a.disk_budget_mb, a.segment_s, a.flush_s, a.max_request_s) == (2000, 60, 1.0, 1800)
    assert (a.worker_nice, a.worker_timeout_s, a.calibrate_on_startup) == (10, 600, False)
    assert a.detector.max_speed == 0.4 and a.detector.min_radius_ratio == 2.0
    assert a.gates.max_rejected_fraction == 0.3 and a.gates.max_sigma == {}
    text = TRI + (
        '[agent]\nstate_dir = "state"\nlog_dir = "/tmp/l"\n[agent.detector]\nmax_speed = 0.3\n'
        "[agent.gates.max_sigma]\nwheel_diameter = 0.001\nsteering_offset_deg = 0.2\n"
    )
    spec = load_robot(_write(tmp_path, text))
    assert spec.agent.state_dir == tmp_path.resolve() / "state"
    assert spec.agent.log_dir == Path("/tmp/l") and spec.agent.detector.max_speed == 0.3
    sigma = spec.agent.gates.max_sigma
    assert sigma == {"wheel_diameter": 0.001, "steering_offset": pytest.approx(math.radians(0.2))}
    spec = load_robot(_write(tmp_path, TRI + '[agent]\nstate_dir = "s"\n'))
    assert spec.agent.log_dir == tmp_path.resolve() / "s" / "logs"


def test_zenoh_defaults_and_config_file(tmp_path):
    z = load_robot(_write(tmp_path, TRI)).zenoh
    assert (z.mode, z.listen, z.connect, z.config, z.multicast_scouting) == (
        "peer",
        ("tcp/127.0.0.1:7447",),
        (),
        None,
        False,
    )
    (tmp_path / "z.json5").write_text("{}")
    text = TRI + '[zenoh]\nmode = "client"\nconnect = ["tcp/[::1]:7447", "udp/10.0.0.2:7448"]\n'
    z = load_robot(_write(tmp_path, text + 'config = "z.json5"\n')).zenoh
    assert z.connect == ("tcp/[::1]:7447", "udp/10.0.0.2:7448")
    assert z.config == tmp_path.resolve() / "z.json5" and z.mode == "client"


def test_can_joint_mapping_of_a_differential_robot(tmp_path):
    spec = load_robot(_write(tmp_path, DIFF + DIFF_CAN))
    assert spec.can is not None and spec.can.roles == ("left", "right")
    left = spec.can.joints["left"]
    assert left.kind == "counter" and left.gear_ratio == 1.0
    assert left.rad_per_count == pytest.approx(2 * math.pi / 163840)
    assert spec.can.policy == "pair" and spec.can.dbc == DIFFERENTIAL_DBC


def test_tricycle_general_form_takes_the_reference_defaults(tmp_path):
    text = TRI + '[can.joints.steering]\nkind = "angle"\nscale = -1\n'
    spec = load_robot(_write(tmp_path, text))
    assert spec.can is not None and spec.can.steering.rad_per_unit == pytest.approx(-math.pi / 180)
    assert spec.can.steering.message == "SteeringTPDO1" and spec.can.wheel.gear_ratio == 20
