"""The new-user matrix: `selfcal calibrate|simulate|record` as processes, each mistake a user
makes, each answered with the right exit code, a message that says what is wrong, no
traceback, and no computed result lost.

Calibrations run on one short simulated drive (half a spiral turn, no people), so the whole
module takes well under a minute and a half.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

from agent.rig import free_port

REPO = Path(__file__).resolve().parents[1]


@dataclass
class World:
    """Files a user might hand selfcal, made once for the module."""

    root: Path
    log: Path
    robot: Path
    rad_robot: Path
    yaw_robot: Path
    empty: Path
    magic: Path
    plain_dir: Path
    bag: Path
    cut: Path
    head: Path
    regular: Path
    silent_robot: Path


def selfcal(*args: object, env: dict[str, str | None] | None = None, timeout: float = 120):
    """Run ``selfcal ARGS`` as a user would (a fresh interpreter); returns the process.

    ``env`` entries replace the environment's; None removes one.
    """
    base = dict(os.environ, PYTHONPATH=str(REPO))
    for key, value in (env or {}).items():
        base.pop(key, None)
        if value is not None:
            base[key] = value
    return subprocess.run(
        [sys.executable, "-m", "agent.cli", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=base,
        cwd=REPO,
    )


def split_into_bag(log: Path, bag: Path, parts: int = 2) -> list[Path]:
    """Write ``log`` as a ROS 2 bag directory: metadata.yaml and ``parts`` split files."""
    bag.mkdir()
    with open(log, "rb") as f:
        messages = list(make_reader(f).iter_messages())
    per = math.ceil(len(messages) / parts)
    files = []
    for k in range(parts):
        files.append(bag / f"{bag.name}_{k}.mcap")
        with open(files[-1], "wb") as out:
            writer = Writer(out)
            writer.start(profile="ros2", library="test")
            ids: dict[int, int] = {}
            for schema, channel, msg in messages[k * per : (k + 1) * per]:
                if channel.id not in ids:
                    sid = writer.register_schema(schema.name, schema.encoding, schema.data)
                    ids[channel.id] = writer.register_channel(
                        channel.topic, channel.message_encoding, sid
                    )
                writer.add_message(ids[channel.id], msg.log_time, msg.data, msg.publish_time)
            writer.finish()
    names = "\n".join(f"    - {f.name}" for f in files)
    (bag / "metadata.yaml").write_text(
        "rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: mcap\n"
        f"  relative_file_paths:\n{names}\n"
    )
    return files


def _edit(text: str, old: str, new: str) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


@pytest.fixture(scope="module")
def world(sim_logs, tmp_path_factory) -> World:
    from drivers.sim.manoeuvre import Spiral

    paths = sim_logs(model="tricycle", seed=5, people=0, spiral=Spiral(turns=0.5))
    root = tmp_path_factory.mktemp("newuser")
    text = paths["robot"].read_text()
    rad = root / "rad.toml"  # degrees written without _deg: taken as radians
    rad.write_text(_edit(text, "steering_offset_deg = ", "steering_offset = "))
    yaw = root / "yaw.toml"  # the laser mounted backwards
    yaw.write_text(_edit(text, "laser_yaw_deg = 0.0", "laser_yaw_deg = 180.0"))
    (root / "empty.mcap").write_bytes(b"")
    (root / "magic.mcap").write_bytes(b"\x89MCAP0\r\n")
    (root / "plain").mkdir()
    (root / "plain" / "notes.txt").write_text("not a bag")
    split_into_bag(paths["log"], root / "drive_bag")
    data = paths["log"].read_bytes()
    (root / "cut.mcap").write_bytes(data[: len(data) - 200_000])  # the last 200 kB lost
    (root / "head.mcap").write_bytes(data[:200_000])  # only the first 200 kB
    (root / "regular").write_text("a file, not a directory")
    silent = root / "silent.toml"  # sensors configured on ports where nothing answers
    silent.write_text(
        text
        + '\n[nav350]\nhost = "127.0.0.1"\nport = 1\n'
        + '[can]\ninterface = "socketcand"\nhost = "127.0.0.1"\nport = 2\nchannel = "can0"\n'
    )
    return World(
        root, paths["log"], paths["robot"], rad, yaw, root / "empty.mcap",
        root / "magic.mcap", root / "plain", root / "drive_bag", root / "cut.mcap",
        root / "head.mcap", root / "regular", silent,
    )


def calibrate_args(w: World, log: Path | None = None, robot: Path | None = None, **opts):
    args = ["calibrate", log or w.log, "--robot", robot or w.robot]
    opts.setdefault("output", w.root / "out" / "r.json")
    for key, value in opts.items():
        args += [f"--{key.replace('_', '-')}", value]
    return args


# (id, argv from the world, exit code, phrases the message must hold)
MATRIX = [
    ("output under /proc", lambda w: calibrate_args(w, output="/proc/r.json"), 2, ["/proc/r.json"]),
    (
        "output under a regular file",
        lambda w: calibrate_args(w, output=w.regular / "r.json"),
        2,
        ["regular", "not a directory"],
    ),
    (
        "output is a directory",
        lambda w: calibrate_args(w, output=w.plain_dir),
        2,
        ["is a directory"],
    ),
    (
        "report directory not writable",
        lambda w: calibrate_args(w, report="/proc/report"),
        2,
        ["/proc/report"],
    ),
    (
        "ros params under a regular file",
        lambda w: calibrate_args(w, ros_params=w.regular / "p.yaml"),
        2,
        ["p.yaml"],
    ),
    ("log is a plain directory", lambda w: calibrate_args(w, log=w.plain_dir), 2,
     ["not a ROS 2 bag"]),
    ("robot file is a directory", lambda w: calibrate_args(w, robot=w.plain_dir), 2,
     ["plain", "directory"]),
    ("empty log", lambda w: calibrate_args(w, log=w.empty), 2, ["empty"]),
    ("log holds only the magic", lambda w: calibrate_args(w, log=w.magic), 2,
     ["only the MCAP magic"]),
    (
        "log is its first 200 kB",
        lambda w: calibrate_args(w, log=w.head),
        2,
        ["no complete chunk"],
    ),
    ("segment length 0", lambda w: calibrate_args(w, segment_length=0), 2, ["--segment-length"]),
    ("segment length nan", lambda w: calibrate_args(w, segment_length="nan"), 2, ["positive"]),
    ("simulate --turns 0", lambda w: ["simulate", "--output-dir", w.root / "s", "--turns", "0"],
     2, ["--turns"]),
    ("simulate --turns -1", lambda w: ["simulate", "--output-dir", w.root / "s", "--turns", "-1"],
     2, ["--turns"]),
    ("simulate --seed -5", lambda w: ["simulate", "--output-dir", w.root / "s", "--seed", "-5"],
     2, ["--seed"]),
    ("simulate --range-sigma -1",
     lambda w: ["simulate", "--output-dir", w.root / "s", "--range-sigma", "-1"], 2,
     ["--range-sigma"]),
    ("simulate --people -3", lambda w: ["simulate", "--output-dir", w.root / "s", "--people", "-3"],
     2, ["--people"]),
    ("simulate into /proc", lambda w: ["simulate", "--output-dir", "/proc/sim"], 2, ["/proc/sim"]),
    ("record --seconds 0",
     lambda w: ["record", "--robot", w.silent_robot, "--output", w.root / "x.mcap",
                "--seconds", "0"],
     2, ["--seconds"]),
    ("record into /proc",
     lambda w: ["record", "--robot", w.silent_robot, "--output", "/proc/x.mcap"], 2,
     ["/proc/x.mcap"]),
    (
        "record: no sensor answers",
        lambda w: ["record", "--robot", w.silent_robot, "--output", w.root / "rec.mcap",
                   "--seconds", "1"],
        3,
        ["nav350 delivered no messages", "can delivered no messages"],
    ),
]


@pytest.mark.parametrize(
    ("argv", "code", "phrases"), [c[1:] for c in MATRIX], ids=[c[0] for c in MATRIX]
)
def test_matrix(world, argv, code, phrases):
    proc = selfcal(*argv(world))
    assert "Traceback" not in proc.stderr, proc.stderr
    assert proc.returncode == code, proc.stderr
    for phrase in phrases:
        assert phrase in proc.stderr, proc.stderr
    # Nothing computed, nothing written: a rejected run leaves no result file.
    assert not (world.root / "out" / "r.json").exists()


def test_record_without_data_leaves_no_empty_log(world):
    out = world.root / "rec2.mcap"
    proc = selfcal("record", "--robot", world.silent_robot, "--output", out, "--seconds", "0.5")
    assert proc.returncode == 3 and "Traceback" not in proc.stderr
    assert not out.exists() and "removed the empty" in proc.stderr


def test_unfinished_log_is_salvaged(world, tmp_path):
    out = tmp_path / "r.json"
    proc = selfcal(*calibrate_args(world, log=world.cut, output=out), "--quiet")
    assert "Traceback" not in proc.stderr
    assert proc.returncode in (0, 3), proc.stderr
    result = json.loads(out.read_text())
    assert any("salvaged" in w for w in result["warnings"])


def test_far_off_guess_says_so_and_keeps_its_result(world, tmp_path):
    """The laser mounted backwards: exit 3 says the guess is wrong, the JSON is written."""
    out = tmp_path / "r.json"
    proc = selfcal(*calibrate_args(world, robot=world.yaw_robot, output=out), "--quiet")
    assert "Traceback" not in proc.stderr
    assert proc.returncode == 3, proc.stderr
    for phrase in ("edge of the search box", "initial guess or the bounds", "laser_yaw = 180"):
        assert phrase in proc.stderr
    assert "not exciting enough" not in proc.stderr  # no advice to drive longer
    result = json.loads(out.read_text())
    assert result["initial"]["laser_yaw"] == pytest.approx(math.pi)
    assert "provenance" in result


def test_degrees_taken_as_radians_says_so_and_keeps_its_result(world, tmp_path):
    """steering_offset written in degrees without _deg: a warning on loading, and exit 3
    naming the key to write, with the refused search's JSON kept for a look."""
    out = tmp_path / "r.json"
    proc = selfcal(*calibrate_args(world, robot=world.rad_robot, output=out), "--quiet")
    assert "Traceback" not in proc.stderr
    assert proc.returncode == 3, proc.stderr
    for phrase in ("rad is more than a full turn", "edge of the search box",
                   "initial guess or the bounds", "did you mean steering_offset_deg"):
        assert phrase in proc.stderr, proc.stderr
    assert "not exciting enough" not in proc.stderr
    result = json.loads(out.read_text())
    assert result["initial"]["steering_offset"] == pytest.approx(-56.72)
    assert "steering_offset" in result["at_edge"]


def test_bag_directory_calibrates_with_every_output(world, tmp_path):
    """A split ROS 2 bag as the log; every export; nothing written outside the paths asked."""
    home = tmp_path / "home"
    home.mkdir()
    out = tmp_path / "res"
    proc = selfcal(
        *calibrate_args(
            world,
            log=world.bag,
            output=out / "r.json",
            report=out / "report",
            ros_params=out / "p.yaml",
            calibration_toml=out / "c.toml",
            urdf_snippet=out / "laser.urdf",
            tf_static=out / "tf.json",
        ),
        env={"HOME": str(home), "MPLCONFIGDIR": None, "XDG_CACHE_HOME": None,
             "XDG_CONFIG_HOME": None},
    )
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    assert "calibrated" in proc.stdout and "mm" in proc.stdout  # the summary
    assert list(home.iterdir()) == []  # no font cache in ~/.cache
    result = json.loads((out / "r.json").read_text())
    for key in ("parameters", "uncertainty", "initial", "cost", "pairs", "warnings", "timing"):
        assert key in result
    prov = result["provenance"]
    assert prov["log"]["path"] == str(world.bag) and len(prov["log"]["sha256"]) == 64
    assert prov["robot_file"]["path"] == str(world.robot)
    assert prov["bounds"]["wheelbase"] > 0 and prov["initial"] == result["initial"]
    assert prov["data"]["end_ns"] > prov["data"]["start_ns"]
    assert prov["selfcal_version"] and prov["run"]["started"] <= prov["run"]["finished"]
    # Both split files were read: the data span covers the whole drive.
    assert prov["data"]["duration_s"] > 30
    params = result["parameters"]
    toml = tomllib.loads((out / "c.toml").read_text())["initial"]
    assert math.isclose(math.radians(toml["steering_offset_deg"]), params["steering_offset"])
    assert toml["wheelbase"] == params["wheelbase"]
    assert "  ros__parameters:\n" in (out / "p.yaml").read_text()
    assert f"{params['laser_x']!r}" in (out / "laser.urdf").read_text()
    tf = json.loads((out / "tf.json").read_text())["transforms"][0]
    assert math.isclose(
        2 * math.atan2(tf["transform"]["rotation"]["z"], tf["transform"]["rotation"]["w"]),
        params["laser_yaw"],
        abs_tol=1e-12,
    )
    for png in ("trajectories.png", "residuals.png", "cost.png"):
        assert (out / "report" / png).stat().st_size > 10_000
    leftovers = [p.name for p in out.rglob("*") if p.name.startswith(".")]
    assert leftovers == []  # no temporary files left beside the outputs


def test_version_and_defaults_in_every_help():
    proc = selfcal("--version")
    assert proc.returncode == 0 and proc.stdout.startswith("selfcal ")
    from agent.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    for name, child in sub.choices.items():
        text = child.format_help()
        for action in child._actions:
            if not action.option_strings or action.required or action.help == "==SUPPRESS==":
                continue
            if action.dest == "help":
                continue
            formatter = child._get_formatter()
            assert "default" in formatter._get_help_string(action).lower(), (name, action.dest)
        assert "usage" in text


def _readme_walkthrough() -> str:
    """The README's "first hour on the virtual robot" commands, as written."""
    text = (REPO / "README.md").read_text(encoding="utf-8")
    section = text.split("### The first hour on the virtual robot", 1)[1]
    return section.split("```\n", 2)[1]


def test_readme_first_hour_from_init_to_a_calibration(tmp_path):
    """A new user runs only the README's commands, in an empty folder: init, a virtual
    robot, doctor, record, inspect, calibrate; the result is within the engine's
    tolerances of the simulator's truth. The ports are swapped for free ones (other tests
    may hold the README's), nothing else is changed."""
    script = _readme_walkthrough()
    assert script.startswith("selfcal init --model tricycle")
    for port in ("2111", "29536"):
        assert port in script
        script = script.replace(port, str(free_port()))
    listen = f"tcp/127.0.0.1:{free_port()}"
    script = script.replace('state_dir = "state"\n',
                            f'state_dir = "state"\n[zenoh]\nlisten = ["{listen}"]\n')
    bin_dir = Path(sys.executable).parent
    env = dict(os.environ, PYTHONPATH=str(REPO), PATH=f"{bin_dir}:{os.environ['PATH']}")
    (tmp_path / "walk.sh").write_text(script)
    proc = subprocess.run(["bash", "walk.sh"], cwd=tmp_path, capture_output=True, text=True,
                          timeout=400, env=env)
    out = proc.stdout + proc.stderr
    assert "Traceback" not in out, out
    assert proc.returncode == 0, out  # the last command, calibrate, after kill %1 succeeded
    # doctor: nothing failed; the parked robot's wheel is the one warning.
    assert "FAIL " not in proc.stdout.replace("0 FAIL", ""), out
    assert "warn  can wheel counting" in proc.stdout, out
    assert "manoeuvres the agent's detector finds" in proc.stdout, out
    result = json.loads((tmp_path / "result.json").read_text())
    assert result["provenance"]["window"]["source"] == "manoeuvre"
    from drivers.sim.truth import errors, load_truth, table, within_tolerance

    truth = load_truth(tmp_path / "sim" / "drive.truth.json")
    errs = errors(result["parameters"], truth, list(result["parameters"]))
    assert len(errs) >= 7 and all(within_tolerance(errs).values()), table(errs)
