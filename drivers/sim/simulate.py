"""The virtual robot: a calibration drive simulated into a log in the contract, plus truth.

``simulate(SimConfig(...))`` gives a SimLog; ``write(sim, directory, name)`` writes
``NAME.mcap``, ``NAME.robot.toml`` (the initial guess and box, as a user would write it)
and ``NAME.truth.json`` (true, initial, bounds, noise; SI and rad).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from contract.choices import STOP_PAUSE
from contract.params import is_angle, laser_pose, model_params
from contract.se2 import compose
from contract.writer import LogWriter
from drivers.sim import drive as legs
from drivers.sim.knock import Knock
from drivers.sim.lasers import LaserMount, LaserScans, draw_mounts, render
from drivers.sim.manoeuvre import Spiral, commands
from drivers.sim.references import REFERENCE, Reference
from drivers.sim.robot import drive
from drivers.sim.scanner import ScannerModel, scan
from drivers.sim.world import circle_segments, make_world

__all__ = ["REFERENCE", "Reference", "SimConfig", "SimLog", "simulate", "write"]
START_NS = 1_765_000_000_000_000_000


@dataclass(frozen=True)
class SimConfig:
    model: str = "tricycle"
    seed: int = 0
    spiral: Spiral = field(default_factory=Spiral)
    drive: legs.Drive | None = None  # a drive made of legs instead of the spiral
    scanner: ScannerModel = field(default_factory=ScannerModel)
    people: int = 0
    time_offset: float = 0.0  # scan stamp minus true time of the first beam (s)
    estimate_time_offset: bool = False
    time_offset_bound: float = 0.05  # the robot file's search half-width when estimated (s)
    joint_rate_hz: float = 25.0
    sim_rate_hz: float = 400.0
    ticks_per_rev: int = 163840
    steering_sigma_deg: float = 0.05
    steering_resolution_deg: float = 0.01
    truth_fraction: tuple[float, float] = (0.3, 0.8)  # |true - initial| / half-width
    truth: dict[str, float] | None = None  # a given true robot instead of a random draw
    knock: Knock | None = None  # the laser knocked part-way (truth changes at knock.at_s)
    lasers: tuple[LaserMount, ...] = ()  # several scanners (drivers.sim.lasers) for /scan
    # The sensors' noise (joints and scans) from this seed instead of ``seed``'s stream:
    # the same world, truth and path with fresh noise (bench.noise_share). None: one stream.
    noise_seed: int | None = None


@dataclass
class SimLog:
    config: SimConfig
    true: dict[str, float]
    initial: dict[str, float]
    bounds: dict[str, float]
    joint_names: list[str]
    joint_stamps: np.ndarray  # ns
    joint_positions: np.ndarray  # measured, as logged
    scan_stamps: np.ndarray  # ns (header stamps, with the time offset)
    scan_ranges: np.ndarray
    scan_poses: np.ndarray  # true robot pose at each scan's first beam
    joint_poses: np.ndarray  # true robot pose at each joint sample
    segments: np.ndarray
    true_after: dict[str, float] | None = None  # the truth after the knock, if any
    knock_ns: int | None = None  # the knock's instant on the log clock
    lasers: dict[str, LaserScans] = field(default_factory=dict)  # several scanners, by name


def draw_truth(config: SimConfig, rng: np.random.Generator) -> dict[str, float]:
    """True parameters inside the box but away from its centre (or the config's own)."""
    ref = REFERENCE[config.model]
    if config.truth is not None:
        return {**config.truth, "time_offset": config.time_offset}
    true = {}
    for name, centre in ref["initial"].items():
        lo, hi = config.truth_fraction
        delta = ref["bounds"][name] * rng.uniform(lo, hi) * rng.choice((-1.0, 1.0))
        true[name] = centre + delta
    true["time_offset"] = config.time_offset
    return true


def _people(rng: np.random.Generator, segments: np.ndarray, count: int):
    """Walking people: each a 0.2 m circle pacing a line across the room at ~1 m/s."""
    lo, hi = segments[:, :2].min(axis=0), segments[:, :2].max(axis=0)
    walks = [
        (rng.uniform(lo + 0.5, hi - 0.5), rng.uniform(lo + 0.5, hi - 0.5), rng.uniform(0.7, 1.2))
        for _ in range(count)
    ]

    def at(t: float) -> np.ndarray:
        parts = []
        for a, b, v in walks:
            length = max(float(np.hypot(*(b - a))), 0.1)
            phase = (t * v / length) % 2.0
            s = phase if phase <= 1.0 else 2.0 - phase
            c = a + s * (b - a)
            parts.append(circle_segments(c[0], c[1], 0.2, 8))
        return np.vstack(parts) if parts else np.zeros((0, 4))

    return at


def spiral_manoeuvre(
    model: str, spiral: Spiral, stops: int = 0, pause: float = STOP_PAUSE
) -> legs.Drive:
    """Model ``model``'s manoeuvre (``drive.model_manoeuvre``) with ``spiral``'s radii,
    turns and speed; ``stops`` of ``pause`` s in the inward spiral and at the turn."""
    return legs.model_manoeuvre(model, spiral.r_max, spiral.r_min, spiral.turns, spiral.speed,
                                stops=stops, pause=pause)


def _commands(
    config: SimConfig, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Times, speed, curvature and lateral speed. Without a drive: the spiral, or for a
    model that needs more (``contract.params`` manoeuvre), that model's manoeuvre with
    the spiral's radii, turns and speed."""
    drive_ = config.drive
    plan = model_params(config.model).manoeuvre
    if drive_ is None and (plan.sway or plan.reverse) and not config.spiral.straight:
        drive_ = spiral_manoeuvre(config.model, config.spiral)
    if drive_ is not None:
        c = legs.commands(drive_, dt)
        return c.t, c.speed, c.curvature, c.sideways
    t, v, k = commands(config.spiral, dt)
    return t, v, k, np.zeros_like(v)


def _measured_joints(
    config: SimConfig,
    true: dict[str, float],
    rng: np.random.Generator,
    times: np.ndarray,
    joints: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Sample times (s) and joints as the sensors report them, at the joint rate."""
    jt = np.arange(0.0, times[-1], 1.0 / config.joint_rate_hz)
    roles = list(REFERENCE[config.model]["joints"])
    true_joints = np.column_stack(
        [np.interp(jt, times, joints[:, k]) for k in range(len(roles))]
    )
    tick = 2 * np.pi / config.ticks_per_rev
    measured = np.floor(true_joints / tick) * tick  # encoders
    if "steering" in roles:  # the steering sensor: offset, scale, noise, resolution
        k = roles.index("steering")
        if "steering_offset" in true:
            offset = np.full(len(jt), true["steering_offset"])
        else:  # the offset of the direction the wheel rolls (backlash)
            backwards = np.gradient(true_joints[:, 0]) < 0.0
            offset = np.where(
                backwards, true["steering_offset_reverse"], true["steering_offset_forward"]
            )
        steer = (true_joints[:, k] - offset) / true.get("steering_scale", 1.0)
        steer += rng.normal(0.0, math.radians(config.steering_sigma_deg), len(jt))
        res = math.radians(config.steering_resolution_deg)
        measured[:, k] = np.round(steer / res) * res if res > 0 else steer
    return jt, measured


@dataclass
class SimJoints:
    """Joint samples only (no world, no scans): stamps (ns), positions in the log
    contract (model's joint order), the true and initial parameters."""

    stamps: np.ndarray
    positions: np.ndarray
    true: dict[str, float]
    initial: dict[str, float]


def simulate_joints(config: SimConfig) -> SimJoints:
    """The joint states of the config's drive, without rendering scans (cheap). The noise
    draws differ from ``simulate`` with the same seed (no world is drawn)."""
    rng = np.random.default_rng(config.seed)
    true = draw_truth(config, rng)
    dt = 1.0 / config.sim_rate_hz
    times, speed, curvature, lateral = _commands(config, dt)
    _, joints = drive(config.model, true, dt, speed, curvature, lateral)
    jt, measured = _measured_joints(config, true, rng, times, joints)
    start = START_NS + config.seed * 1_000_000_000
    stamps = start + np.round(jt * 1e9).astype(np.int64)
    return SimJoints(stamps, measured, true, dict(REFERENCE[config.model]["initial"]))


def simulate(config: SimConfig) -> SimLog:
    """Simulate the calibration manoeuvre with the config's true robot and sensors."""
    rng = np.random.default_rng(config.seed)
    ref = REFERENCE[config.model]
    true = draw_truth(config, rng)
    dt = 1.0 / config.sim_rate_hz
    times, speed, curvature, lateral = _commands(config, dt)
    poses, joints = drive(config.model, true, dt, speed, curvature, lateral)
    # Start somewhere in a world made around the path.
    segments = make_world(poses[:, :2], rng)
    people = _people(rng, segments, config.people)
    extrinsic = np.array(laser_pose(true))
    knock = config.knock

    def robot_at(t: np.ndarray) -> np.ndarray:
        return np.column_stack([np.interp(t, times, poses[:, k]) for k in range(3)])

    def laser_at(t: np.ndarray) -> np.ndarray:
        on_robot = extrinsic if knock is None else knock.extrinsic_at(t, true)
        return compose(robot_at(t), on_robot)

    # Joints at the joint rate, as the sensors report them.
    noise = rng if config.noise_seed is None else np.random.default_rng(config.noise_seed)
    jt, measured = _measured_joints(config, true, noise, times, joints)

    start = START_NS + config.seed * 1_000_000_000
    if config.lasers:
        return _with_lasers(config, true, jt, measured, robot_at, segments, people, times, start,
                            rng, noise)
    # Scans: the first beam at t, every 1/rate; the stamp carries the time offset.
    sc = config.scanner
    st = np.arange(0.05, times[-1] - 1.0 / sc.rate_hz, 1.0 / sc.rate_hz)
    if sc.period_jitter > 0:  # irregular scans: each interval the period +- the jitter
        steps = 1.0 / sc.rate_hz + rng.uniform(-sc.period_jitter, sc.period_jitter, len(st))
        st = 0.05 + np.concatenate(([0.0], np.cumsum(steps[:-1])))
        st = st[st < times[-1] - 1.0 / sc.rate_hz]
    ranges = np.empty((len(st), sc.beams), dtype=np.float32)
    for k, t in enumerate(st):
        world = segments if not config.people else np.vstack((segments, people(t)))
        ranges[k] = scan(sc, t, laser_at, world, noise)

    bounds = dict(ref["bounds"])
    bounds["time_offset"] = config.time_offset_bound if config.estimate_time_offset else 0.0
    stamps = st + config.time_offset
    return SimLog(
        config=config,
        true=true,
        initial=dict(ref["initial"]),
        bounds=bounds,
        joint_names=[ref["joints"][r] for r in ref["joints"]],
        joint_stamps=start + np.round(jt * 1e9).astype(np.int64),
        joint_positions=measured,
        scan_stamps=start + np.round(stamps * 1e9).astype(np.int64),
        scan_ranges=ranges,
        scan_poses=robot_at(st),
        joint_poses=robot_at(jt),
        segments=segments,
        true_after=None if knock is None else knock.after(true),
        knock_ns=None if knock is None else start + round(knock.at_s * 1e9),
    )


def _with_lasers(config: SimConfig, true: dict[str, float], jt: np.ndarray,
                 measured: np.ndarray, robot_at, segments: np.ndarray, people, times: np.ndarray,
                 start: int, rng: np.random.Generator, noise: np.random.Generator) -> SimLog:
    """The SimLog of a robot with several scanners (its /scan fields: the first's); the
    mounts drawn from ``rng``, the scans' noise from ``noise``."""
    ref = REFERENCE[config.model]
    kinematic = {n: v for n, v in true.items() if not n.startswith(("laser_", "time_offset"))}
    l_true, l_initial, l_bounds = draw_mounts(
        config.lasers, rng, config.truth_fraction, config.estimate_time_offset,
        config.time_offset_bound,
    )
    if config.truth is not None:  # a given true robot names its lasers' keys itself
        l_true.update({k: v for k, v in config.truth.items() if k in l_true})
    world_at = (lambda t: segments) if not config.people else (
        lambda t: np.vstack((segments, people(t)))
    )
    scans = {m.name: render(m, l_true, robot_at, world_at, times[-1], start, noise)
             for m in config.lasers}
    first = scans[config.lasers[0].name]
    first_s = (first.stamps - start) * 1e-9 - l_true[f"{first.mount.name}.time_offset"]
    keep = [n for n in ref["initial"] if n in kinematic]
    return SimLog(
        config=config,
        true={**kinematic, **l_true},
        initial={**{n: ref["initial"][n] for n in keep}, **l_initial},
        bounds={**{n: ref["bounds"][n] for n in keep}, **l_bounds},
        joint_names=[ref["joints"][r] for r in ref["joints"]],
        joint_stamps=start + np.round(jt * 1e9).astype(np.int64),
        joint_positions=measured,
        scan_stamps=first.stamps,
        scan_ranges=first.ranges,
        scan_poses=robot_at(first_s),
        joint_poses=robot_at(jt),
        segments=segments,
        lasers=scans,
    )


def write_log(sim: SimLog, path: str | Path, laser_poses: np.ndarray | None = None) -> None:
    """The log in the contract, ordered by time: /joint_states and /scan, or, given
    ``laser_poses`` (one per scan), /laser_pose instead of /scan."""
    sc = sim.config.scanner
    with LogWriter(path) as log:
        events = [(int(s), 0, k) for k, s in enumerate(sim.joint_stamps)]
        if sim.lasers:  # several scanners: each on its topic (kind 2 + its number)
            events += [(int(s), 2 + n, k) for n, la in enumerate(sim.lasers.values())
                       for k, s in enumerate(la.stamps)]
        else:
            events += [(int(s), 1, k) for k, s in enumerate(sim.scan_stamps)]
        for stamp, kind, k in sorted(events):
            if kind >= 2:
                _laser_scan(log, list(sim.lasers.values())[kind - 2], stamp, k)
            elif kind == 0:
                log.joint_state(
                    "/joint_states", stamp, sim.joint_names, list(sim.joint_positions[k])
                )
            elif laser_poses is not None:
                log.pose_stamped("/laser_pose", stamp, *laser_poses[k])
            else:
                log.laser_scan(
                    "/scan",
                    stamp,
                    sim.scan_ranges[k],
                    angle_min=sc.angle_min,
                    angle_increment=sc.angle_increment,
                    time_increment=sc.time_increment,
                    scan_time=1.0 / sc.rate_hz,
                    range_min=sc.range_min,
                    range_max=sc.range_max,
                )


def _laser_scan(log: LogWriter, scans: LaserScans, stamp: int, k: int) -> None:
    sc = scans.mount.scanner
    log.laser_scan(
        scans.mount.topic, stamp, scans.ranges[k], angle_min=sc.angle_min,
        angle_increment=sc.angle_increment, time_increment=sc.time_increment,
        scan_time=1.0 / sc.rate_hz, range_min=sc.range_min, range_max=sc.range_max,
        frame_id=scans.mount.frame_id,
    )


def _lasers_toml(sim: SimLog) -> str:
    """The [lasers] tables of a simulated robot with several scanners."""
    return "\n".join(
        f'[lasers.{m.name}]\ntopic = "{m.topic}"\nframe_id = "{m.frame_id}"'
        for m in sim.config.lasers
    ) + "\n"


def robot_toml(sim: SimLog, robot_id: str, laser_topic: str = 'scan = "/scan"') -> str:
    """A robot file with the reference initial guess and box for the simulated robot."""
    if sim.lasers:
        text = reference_robot_toml(
            sim.config.model, robot_id, "", initial=sim.initial, bounds=sim.bounds,
            time_offset=sim.config.estimate_time_offset,
        )
        return text + _lasers_toml(sim)
    return reference_robot_toml(
        sim.config.model,
        robot_id,
        laser_topic,
        initial=sim.initial,
        bounds=sim.bounds,
        time_offset=sim.config.estimate_time_offset,
    )


def reference_robot_toml(
    model: str,
    robot_id: str,
    laser_topic: str = 'scan = "/scan"',
    *,
    initial: dict[str, float] | None = None,
    bounds: dict[str, float] | None = None,
    time_offset: bool = False,
) -> str:
    """A robot file of model ``model``'s reference robot: its [joints], the initial guess
    and box (the reference's unless given), the time offset estimated or not."""
    ref = REFERENCE[model]
    initial = dict(ref["initial"]) if initial is None else initial
    bounds = dict(ref["bounds"]) if bounds is None else bounds

    def entries(values: dict[str, float]) -> list[str]:
        out = []
        for name, value in values.items():
            if name.rpartition(".")[2] == "time_offset" and not time_offset:
                continue
            if is_angle(name):
                out.append(f"{name}_deg = {math.degrees(value)!r}")
            else:
                out.append(f"{name} = {value!r}")
        return out

    lines = [
        "[robot]",
        f'id = "{robot_id}"',
        f'model = "{model}"',
        "[joints]",
        *(f'{role} = "{name}"' for role, name in ref["joints"].items()),
        "[initial]",
        *entries(initial),
        "[bounds]",
        *entries(bounds),
        "[topics]",
        *([laser_topic] if laser_topic else []),
        'joints = "/joint_states"',
    ]
    return "\n".join(lines) + "\n"


def write(sim: SimLog, directory: str | Path, name: str) -> dict[str, Path]:
    """Write NAME.mcap, NAME.robot.toml and NAME.truth.json (+ .truth_traj.npz)."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    paths = {
        "log": directory / f"{name}.mcap",
        "robot": directory / f"{name}.robot.toml",
        "truth": directory / f"{name}.truth.json",
        "trajectory": directory / f"{name}.truth_traj.npz",
    }
    write_log(sim, paths["log"])
    paths["robot"].write_text(robot_toml(sim, name), encoding="utf-8")
    cfg = sim.config
    truth = {
        "model": cfg.model,
        "true": sim.true,
        "initial": sim.initial,
        "bounds": sim.bounds,
        "noise": {
            **{k: v for k, v in asdict(cfg.scanner).items() if k.startswith(("range", "outlier"))},
            "dynamic_obstacles": cfg.people,
            "encoder_ticks_per_rev": cfg.ticks_per_rev,
            "steering_sigma_deg": cfg.steering_sigma_deg,
            "scan_period_jitter_s": cfg.scanner.period_jitter,
        },
        "scanner": asdict(cfg.scanner),
        "seed": cfg.seed,
        "duration_s": float((sim.joint_stamps[-1] - sim.joint_stamps[0]) * 1e-9),
        "manoeuvre": asdict(cfg.spiral) if cfg.drive is None else cfg.drive.describe(),
    }
    if sim.true_after is not None:  # "true" holds before the knock, "true_after" from it
        truth.update(true_after=sim.true_after, knock_ns=sim.knock_ns)
    paths["truth"].write_text(json.dumps(truth, indent=1), encoding="utf-8")
    np.savez_compressed(
        paths["trajectory"],
        scan_stamp_ns=sim.scan_stamps,
        scan_pose=sim.scan_poses,
        joint_stamp_ns=sim.joint_stamps,
        joint_pose=sim.joint_poses,
        world_segments=sim.segments,
    )
    return paths
