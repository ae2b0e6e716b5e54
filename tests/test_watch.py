"""The drift watch's pure parts: verdicts, refusals, confirmation, windows, settings, store;
and the simulator's knocked laser judged by the real engine against its ground truth."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from agent.robotfile import RobotFileError, parse_robot
from agent.watch.confirm import Confirmer, Window
from agent.watch.judge import CONSISTENT, DRIFT, INSUFFICIENT, judge
from agent.watch.store import WatchStore
from agent.watch.windows import Motion, Planner
from contract.watch import WatchSection
from drivers.sim.simulate import reference_robot_toml

IN_FORCE = {"laser_yaw": 0.0, "laser_x": 0.2, "wheel_diameter": 0.15}
SIGMA = {"laser_yaw": math.radians(0.02), "laser_x": 0.0006, "wheel_diameter": 0.00005}


def result(**changes: float) -> dict:
    params = {n: v + changes.get(n, 0.0) for n, v in IN_FORCE.items()}
    return {"parameters": params, "uncertainty": dict(SIGMA), "observable": True,
            "unobservable": [], "pairs": 40, "rejected_pairs": 2}


def test_an_unchanged_window_is_consistent() -> None:
    j = judge(result(laser_yaw=math.radians(0.03)), IN_FORCE, {}, WatchSection())
    assert j.verdict == CONSISTENT and not j.drifted
    assert j.z["laser_yaw"] == pytest.approx(1.5)


def test_a_knocked_laser_is_a_drift_naming_it() -> None:
    j = judge(result(laser_yaw=math.radians(1.5)), IN_FORCE, {}, WatchSection())
    assert j.verdict == DRIFT and j.drifted == ("laser_yaw",)
    assert j.z["laser_yaw"] == pytest.approx(75.0)
    assert "laser_yaw moved +1.5 deg" in j.reasons[0]


def test_the_in_force_sigma_widens_the_combined_sigma() -> None:
    j = judge(result(laser_yaw=math.radians(0.3)), IN_FORCE, {"laser_yaw": math.radians(0.02)},
              WatchSection())
    assert j.z["laser_yaw"] == pytest.approx(15.0 / math.sqrt(2))


def test_many_sigma_but_a_tiny_change_is_no_drift() -> None:
    # 0.2 mm of wheel diameter is 4 sigma... at z_threshold 3 it passes z, not min_change.
    j = judge(result(wheel_diameter=0.0002), IN_FORCE, {}, WatchSection(z_threshold=3.0))
    assert j.verdict == CONSISTENT
    j = judge(result(wheel_diameter=0.0002), IN_FORCE, {},
              WatchSection(z_threshold=3.0, min_change={"wheel_diameter": 0.0001}))
    assert j.verdict == DRIFT and j.drifted == ("wheel_diameter",)


def test_a_big_change_within_sigma_is_no_drift() -> None:
    r = result(laser_x=0.01)
    r["uncertainty"]["laser_x"] = 0.005
    assert judge(r, IN_FORCE, {}, WatchSection()).verdict == CONSISTENT


@pytest.mark.parametrize(
    ("change", "reason"),
    [
        ({"observable": False, "unobservable": ["laser_x"]}, "unobservable: laser_x"),
        ({"pairs": 10, "rejected_pairs": 30}, "30 of 40 pairs rejected"),
        ({"pairs": 0, "rejected_pairs": 0}, "no pairs"),
        ({"error": "not exciting enough"}, "not exciting enough"),
        ({"parameters": {}}, "no estimate"),
    ],
)
def test_refusals_are_insufficient_with_a_reason(change: dict, reason: str) -> None:
    r = {**result(laser_yaw=math.radians(2.0)), **change}
    j = judge(r, IN_FORCE, {}, WatchSection())
    assert j.verdict == INSUFFICIENT and not j.drifted
    assert any(reason in text for text in j.reasons), j.reasons


def _window(i: int, yaw_deg: float, drifted=("laser_yaw",)) -> Window:
    return Window(f"w{i}", tuple(drifted), {"laser_yaw": math.radians(yaw_deg), "laser_x": 0.21},
                  {"laser_yaw": math.radians(0.02), "laser_x": 0.0006},
                  {"laser_yaw": yaw_deg / 0.02})


def test_agreeing_windows_confirm_once() -> None:
    c = Confirmer(WatchSection(confirm=2))
    assert c.feed(DRIFT, _window(1, 1.5)) is None
    assert c.feed(INSUFFICIENT, None) is None  # neither breaks nor extends
    confirmed = c.feed(DRIFT, _window(2, 1.52))
    assert confirmed is not None and confirmed.ids == ["w1", "w2"]
    assert confirmed.drifted == ("laser_yaw",)
    assert c.feed(DRIFT, _window(3, 1.49)) is None  # announced once; adds to it
    assert c.confirmed is not None and c.confirmed.ids == ["w1", "w2", "w3"]


def test_disagreeing_or_interrupted_windows_do_not_confirm() -> None:
    c = Confirmer(WatchSection(confirm=2))
    assert c.feed(DRIFT, _window(1, 0.7)) is None  # straddles the knock: half of it
    assert c.feed(DRIFT, _window(2, 1.5)) is None  # disagrees: a new streak
    assert c.feed(CONSISTENT, None) is None  # breaks it
    assert c.feed(DRIFT, _window(3, 1.5, ("laser_x",))) is None
    assert c.feed(DRIFT, _window(4, 1.5)) is None  # no parameter named by both
    far = _window(5, 1.5, ("laser_yaw", "laser_x"))
    far.estimate["laser_x"] = 0.23  # 20 mm from window 4's (4 mm and 10 x 0.85 mm allowed)
    assert c.feed(DRIFT, far) is None  # one names laser_x, and they disagree on it
    confirmed = c.feed(DRIFT, _window(6, 1.51, ("laser_yaw", "laser_x")))
    assert confirmed is None  # 0.21 against window 5's 0.23: a new streak from window 6
    confirmed = c.feed(DRIFT, _window(7, 1.5, ("laser_yaw", "laser_x")))
    assert confirmed is not None and confirmed.ids == ["w6", "w7"]
    assert confirmed.drifted == ("laser_yaw", "laser_x")
    c.reset()
    assert c.confirmed is None and c.feed(DRIFT, _window(8, 1.5)) is None


def test_a_parameter_at_the_threshold_does_not_hold_back_a_drift_both_windows_see() -> None:
    """The knocked laser's x moved 5 mm, near z_threshold: one window names it, the next
    does not; their estimates agree, so the yaw drift both name is confirmed, naming what
    both name."""
    c = Confirmer(WatchSection(confirm=2))
    assert c.feed(DRIFT, _window(1, 1.49)) is None
    confirmed = c.feed(DRIFT, _window(2, 1.5, ("laser_x", "laser_yaw")))
    assert confirmed is not None and confirmed.ids == ["w1", "w2"]
    assert confirmed.drifted == ("laser_yaw",)
    assert c.feed(DRIFT, _window(3, 1.51, ("laser_x", "laser_yaw"))) is None
    assert c.confirmed is not None and c.confirmed.ids == ["w1", "w2", "w3"]


def test_the_planner_spaces_windows_after_each_reset() -> None:
    spec = WatchSection(window_s=60.0, every_s=20.0)
    p = Planner(spec, start_ns=0)
    s = 1_000_000_000
    assert p.due(59 * s) is None  # no whole window since the reset yet
    assert p.due(60 * s) == (0, 60 * s)
    assert p.due(70 * s) is None
    assert p.due(80 * s) == (20 * s, 80 * s)
    p.reset(100 * s)
    assert p.due(150 * s) is None and p.due(160 * s) == (100 * s, 160 * s)


def test_too_little_motion_is_refused_before_calibrating() -> None:
    p = Planner(WatchSection(min_travel=8.0, min_turn=2 * math.pi), 0)
    assert p.shortfall(20.0, 10.0) == []
    short = p.shortfall(0.5, 0.1)
    assert "too little motion: 0.5 m" in short[0] and "too little turning" in short[1]


def test_motion_counts_travel_and_turn_in_a_window() -> None:
    spec = parse_robot(tomllib.loads(reference_robot_toml("tricycle", "r")))
    m = Motion(spec.model, spec.initial, keep_s=100.0)
    d = spec.initial["wheel_diameter"]
    for k in range(101):  # 1 s at 100 Hz: the wheel turns 2 rad/s, steering straight
        m.feed(k * 10_000_000, np.array([0.02 * k, -spec.initial["steering_offset"]]))
    travel, turn = m.between(0, 1_000_000_000)
    assert travel == pytest.approx(2.0 * d / 2, rel=1e-6) and turn == pytest.approx(0, abs=1e-9)
    assert m.between(0, 500_000_000)[0] == pytest.approx(travel / 2, rel=1e-6)


def _robot(watch: str) -> dict:
    return tomllib.loads(reference_robot_toml("tricycle", "r") + "[agent.watch]\n" + watch)


def test_the_robot_file_section_defaults_and_keys() -> None:
    spec = parse_robot(tomllib.loads(reference_robot_toml("tricycle", "r")))
    assert spec.agent.watch == WatchSection()
    spec = parse_robot(_robot('mode = "auto"\nwindow_s = 90\nconfirm = 3\n'
                              "[agent.watch.min_change]\nlaser_yaw_deg = 0.5\nlaser_x = 0.01\n"))
    w = spec.agent.watch
    assert (w.mode, w.window_s, w.confirm) == ("auto", 90.0, 3)
    assert w.min_change == {"laser_yaw": pytest.approx(math.radians(0.5)), "laser_x": 0.01}
    assert w.change_needed("laser_yaw") == pytest.approx(math.radians(0.5))
    assert w.change_needed("wheelbase") == 0.005


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('mode = "sometimes"', "[agent.watch] mode must be one of ['propose', 'auto', 'off']"),
        ("window_s = -5", "[agent.watch] window_s must be in 10..1800"),
        ("confirm = 1.5", "[agent.watch] confirm must be an integer"),
        ("z_threshold = 0", "[agent.watch] z_threshold must be > 0"),
        ("every = 3", "[agent.watch] unknown key 'every'"),
        ("[agent.watch.min_change]\nlaser_yaw = -1", "laser_yaw must be > 0"),
        ("[agent.watch.min_change]\nwheel_diameter_deg = 1", "wheel_diameter is not an angle"),
        ("[agent.watch.min_change]\nspeed = 1", "unknown key 'speed' for model tricycle"),
    ],
)
def test_bad_watch_settings_are_named(text: str, message: str) -> None:
    with pytest.raises(RobotFileError) as err:
        parse_robot(_robot(text + "\n"))
    assert message in str(err.value)


def test_the_store_keeps_the_newest_windows(tmp_path: Path) -> None:
    store = WatchStore(tmp_path, keep=3)
    for k in range(5):
        store.record({"id": f"2026T{k:02d}", "verdict": CONSISTENT})
    assert [e["id"] for e in store.recent()] == ["2026T04", "2026T03", "2026T02"]
    assert store.recent(1)[0]["id"] == "2026T04"
    assert store.entry("2026T00") is None and store.entry("../x") is None
    (tmp_path / "watch" / "2026T05.json").write_text("{not json")
    assert [e["id"] for e in store.recent()][:1] == ["2026T04"]
    (tmp_path / "watch" / "2026T06.json").write_text("[" * 100_000 + "]" * 100_000)
    assert [e["id"] for e in store.recent()][:1] == ["2026T04"]  # found by a fuzz run
    assert store.entry("2026T06") is None


def test_the_knocked_laser_drifts_and_the_engine_finds_the_new_truth(tmp_path: Path) -> None:
    """Simulator and engine: windows before the knock are consistent with the truth, after
    it a drift naming laser_yaw, its estimate within the engine's tolerance of the new pose."""
    from agent.robotfile import load_robot
    from calib.calibrate import calibrate, settings_from_table
    from contract.log import load_log
    from drivers.sim import drive as legs
    from drivers.sim.knock import Knock
    from drivers.sim.simulate import SimConfig, simulate, write
    from drivers.sim.truth import TOLERANCE

    knock = Knock(at_s=100.0, laser_yaw=math.radians(1.5), laser_x=0.005)
    sim = simulate(SimConfig(seed=2, drive=legs.ordinary_driving(2), people=1, knock=knock))
    assert sim.true_after is not None and sim.knock_ns == sim.joint_stamps[0] + 100_000_000_000
    assert sim.true_after["laser_yaw"] - sim.true["laser_yaw"] == pytest.approx(knock.laser_yaw)
    paths = write(sim, tmp_path, "knocked")
    truth = __import__("json").loads(paths["truth"].read_text())
    assert truth["knock_ns"] == sim.knock_ns and truth["true_after"]["laser_x"] == pytest.approx(
        sim.true["laser_x"] + 0.005)
    spec = load_robot(paths["robot"])
    log = load_log([paths["log"]], spec)
    t0 = int(sim.joint_stamps[0])
    verdicts = {}
    for name, start_s in (("before", 20.0), ("after", 120.0)):
        start = t0 + int(start_s * 1e9)
        out = calibrate(log.between(start, start + 60_000_000_000), spec,
                        settings_from_table({})).to_json()
        j = judge(out, sim.true, {}, WatchSection())
        verdicts[name] = (j, out)
    before, _ = verdicts["before"]
    assert before.verdict == CONSISTENT, before
    after, out = verdicts["after"]
    assert after.verdict == DRIFT and "laser_yaw" in after.drifted, after
    err = out["parameters"]["laser_yaw"] - sim.true_after["laser_yaw"]
    assert abs(err) <= TOLERANCE["laser_yaw"], math.degrees(err)


def test_the_fleet_table_shows_the_drift() -> None:
    from agent.commands.watch import COLUMNS, format_drift

    assert "DRIFT" in COLUMNS and COLUMNS[-1] == "WHEN"
    assert format_drift({}) == ""
    assert format_drift({"watch": {"mode": "off", "last": None}}) == "off"
    last = {"verdict": "consistent", "id": "w1"}
    assert format_drift({"watch": {"mode": "propose", "last": last}}) == "consistent"
    drift = {"drifted": ["laser_yaw", "laser_x"], "applied": None}
    assert format_drift({"watch": {"drift": drift}}) == "laser_yaw,laser_x proposed"
    assert format_drift({}, {**drift, "applied": "w2"}) == "laser_yaw,laser_x applied"


@pytest.mark.parametrize(
    ("drive", "people"),
    [("straight", 0), ("slow", 0), ("still", 0), ("ordinary", 3)],
)
def test_healthy_robots_raise_no_drift(drive: str, people: int, tmp_path: Path) -> None:
    """Correct calibration: long straights, creeping, standing still, ordinary driving with
    three people walking by give no drift (the engine judges what the planner lets by)."""
    from calib.calibrate import InsufficientData, calibrate, settings_from_table
    from contract.log import load_log
    from contract.robotfile import load_robot
    from drivers.sim import drive as legs
    from drivers.sim.simulate import REFERENCE, SimConfig, simulate, write

    drives = {"straight": legs.straight_drive(20.0, 0.4), "slow": legs.slow_driving(3.0, 0.05),
              "still": legs.standing_still(60.0), "ordinary": legs.ordinary_driving(1)}
    truth = dict(REFERENCE["tricycle"]["initial"])
    sim = simulate(SimConfig(seed=3, drive=drives[drive], people=people, truth=truth))
    paths = write(sim, tmp_path, drive)
    spec = load_robot(paths["robot"])
    log = load_log([paths["log"]], spec)
    spec_w = WatchSection()
    motion = Motion(spec.model, spec.initial, keep_s=1e4)
    for t, q in zip(log.joints.stamps_ns, log.joints.positions, strict=True):
        motion.feed(int(t), q)
    start = int(log.joints.stamps_ns[0])
    end = start + int(spec_w.window_s * 1e9)
    short = Planner(spec_w, start).shortfall(*motion.between(start, end))
    if drive in ("still", "slow", "straight"):
        assert short, "the planner lets a window without turning through"
    try:
        out = calibrate(log.between(start, end), spec, settings_from_table({})).to_json()
    except InsufficientData as exc:
        out = {**(exc.result.to_json() if exc.result else {}), "error": str(exc)}
    j = judge(out, spec.initial, {}, spec_w)
    assert j.verdict != DRIFT, j
    if drive == "ordinary":
        assert not short and j.verdict == CONSISTENT, j


def test_the_acl_lets_the_fleet_hear_drift_and_ask_watch_but_not_apply() -> None:
    from agent.acl import robot_acl

    acl = robot_acl("r1", technicians=["tech"], fleet=["fleet"])
    rules = {r["id"]: r for r in acl["rules"]}
    fleet = next(p for p in acl["policies"] if p["subjects"] == ["fleet"])["rules"]
    heard = {k for rid in fleet for k in rules[rid]["key_exprs"]}
    assert {"selfcal/r1/drift", "selfcal/r1/watch", "selfcal/*/drift", "selfcal/*/watch"} <= heard
    assert "selfcal/r1/trigger" not in heard  # applying is a trigger: technicians only
    tech = next(p for p in acl["policies"] if p["subjects"] == ["technicians"])["rules"]
    assert "selfcal/r1/trigger" in {k for rid in tech for k in rules[rid]["key_exprs"]}


def test_a_knock_needs_a_time_and_ordinary_driving_is_not_the_manoeuvre() -> None:
    from agent.detector import ManoeuvreDetector
    from drivers.sim import drive as legs
    from drivers.sim.knock import Knock
    from drivers.sim.simulate import SimConfig, simulate_joints

    for bad in (-1.0, math.nan):
        with pytest.raises(ValueError, match="at_s"):
            Knock(at_s=bad)
    joints = simulate_joints(SimConfig(seed=1, drive=legs.ordinary_driving(2)))
    detector = ManoeuvreDetector("tricycle", joints.initial)
    found = [d for t, q in zip(joints.stamps, joints.positions, strict=True)
             if (d := detector.feed(int(t), q)) is not None]
    assert found == []
    assert (joints.stamps[-1] - joints.stamps[0]) / 1e9 > 180.0  # two loops of ~99 s


def _with_covariance(r: dict, names: list[str], matrix: np.ndarray) -> dict:
    return {**r, "covariance": {"estimated": names, "matrix": matrix.tolist()}}


RADII = {"wheel_radius_left": 0.075, "wheel_radius_right": 0.075}


def _radii_result(left: float, right: float, cov: np.ndarray) -> dict:
    r = {"parameters": {"wheel_radius_left": 0.075 + left, "wheel_radius_right": 0.075 + right},
         "uncertainty": {n: float(math.sqrt(cov[k, k])) for k, n in enumerate(RADII)},
         "observable": True, "unobservable": [], "pairs": 40, "rejected_pairs": 2}
    return _with_covariance(r, list(RADII), cov)


# The two radii, each within 0.1 mm (1 sigma) alone, their difference pinned to 5 um.
CORRELATED = np.array([[1.0, 0.9975], [0.9975, 1.0]]) * 1e-4**2


def test_the_full_covariance_sees_the_radii_move_apart() -> None:
    """Each radius moves 0.3 mm (3 sigma alone, correlated 0.9975): apart, the joint z is
    about 85 (a drift the diagonal misses); together, about 3 (consistent)."""
    spec = WatchSection()
    apart = judge(_radii_result(0.0003, -0.0003, CORRELATED), RADII, {}, spec)
    assert all(abs(z) == pytest.approx(3.0) for z in apart.z.values())
    assert apart.verdict == DRIFT and set(apart.drifted) == set(RADII)
    assert apart.z_joint == pytest.approx(0.0006 / math.sqrt(2 * 1e-8 * 0.0025), rel=0.02)
    assert "full covariance" in apart.reasons[0]
    together = judge(_radii_result(0.0003, 0.0003, CORRELATED), RADII, {}, spec)
    assert together.verdict == CONSISTENT and together.z_joint < 3.5


def test_the_joint_z_of_one_parameter_is_its_z_and_needs_the_minimum_change() -> None:
    r = _with_covariance(result(laser_yaw=math.radians(0.06)), ["laser_yaw"],
                         np.array([[math.radians(0.02) ** 2]]))
    j = judge(r, IN_FORCE, {}, WatchSection())
    assert j.z_joint == pytest.approx(3.0, rel=1e-6) and j.verdict == CONSISTENT
    # Tiny radii moving apart: jointly many sigma, but below every minimum change.
    tiny = judge(_radii_result(0.00003, -0.00003, CORRELATED * 1e-2), RADII, {}, WatchSection())
    assert tiny.z_joint > 10 and tiny.verdict == CONSISTENT


def test_the_in_force_covariance_widens_the_joint_sigma() -> None:
    window = _radii_result(0.0003, -0.0003, CORRELATED)
    alone = judge(window, RADII, {}, WatchSection())
    held = _with_covariance({}, list(RADII), CORRELATED)
    both = judge(window, RADII, {}, WatchSection(), in_force_result=held)
    assert both.z_joint == pytest.approx(alone.z_joint / math.sqrt(2), rel=0.02)
    # Its sigma alone (no covariance) counts on the diagonal.
    sigma = {n: 1e-4 for n in RADII}
    diag = judge(window, RADII, sigma, WatchSection())
    assert diag.z_joint < alone.z_joint / 5


@pytest.mark.parametrize(
    "covariance",
    [None, {"estimated": ["laser_yaw"], "matrix": "nonsense"},
     {"estimated": ["laser_yaw"], "matrix": [[1.0, 2.0]]},
     {"estimated": ["laser_yaw"], "matrix": [[float("nan")]]},
     {"estimated": ["steering_offset"], "matrix": [[1e-6]]}],
)
def test_a_missing_or_malformed_covariance_judges_the_diagonal(covariance) -> None:
    r = result(laser_yaw=math.radians(1.5))
    if covariance is not None:
        r["covariance"] = covariance
    j = judge(r, IN_FORCE, {}, WatchSection())
    assert j.z_joint is None and j.verdict == DRIFT and j.drifted == ("laser_yaw",)
