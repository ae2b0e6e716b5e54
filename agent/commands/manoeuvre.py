"""`selfcal manoeuvre --robot ROBOT.toml --output PLAN.json`: the calibration manoeuvre as
a timed profile the robot's controller can play, checked against the detector."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from agent.states import ExitCode
from contract.choices import STOP_PAUSE

PATH_DT = 0.5  # s between the footprint's path samples
MAX_STOPS = 10  # stops in the inward spiral
PAUSE_MARGIN = 0.5  # s: braking and starting are slower than the detector's standing still


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("manoeuvre", help="write the calibration manoeuvre as a timed plan (JSON)")
    p.add_argument("--robot", type=Path, required=True, help="robot file (TOML)")
    p.add_argument("--output", type=Path, required=True, help="plan JSON to write")
    p.add_argument("--r-max", type=float, default=3.0, help="outer radius, m (default 3.0)")
    p.add_argument("--r-min", type=float, default=0.8, help="inner radius, m (default 0.8)")
    p.add_argument("--speed", type=float, default=0.25, help="m/s (default 0.25)")
    p.add_argument("--turns", type=float, default=1.58, help="turns each way (default 1.58)")
    p.add_argument("--handedness", choices=("cw", "ccw"), default="cw", help="inward turn")
    p.add_argument("--dt", type=float, default=0.05, help="plan step, s (default 0.05)")
    p.add_argument(
        "--stops", type=int, default=0,
        help="short stops in the inward spiral, and one where it turns outwards (default 0); "
        "each start and stop pins the laser's clock offset (time_offset) down",
    )
    p.add_argument(
        "--pause", type=float, default=STOP_PAUSE,
        help=f"s at rest at each stop (default {STOP_PAUSE}; at rest longer than the "
        "time_offset box)",
    )
    p.set_defaults(func=run)


def _check_options(args: argparse.Namespace, th) -> str | None:
    """A message naming the first bad option, or None."""
    for name in ("r_max", "r_min", "speed", "turns", "dt"):
        value = getattr(args, name)
        if not (math.isfinite(value) and value > 0):
            return f"--{name.replace('_', '-')} must be a positive number, got {value}"
    if args.r_min >= args.r_max:
        return f"--r-min ({args.r_min}) must be smaller than --r-max ({args.r_max})"
    if args.r_max / args.r_min < th.min_radius_ratio:
        return (
            f"--r-max / --r-min is {args.r_max / args.r_min:.2f}; the detector needs at least "
            f"{th.min_radius_ratio} ([agent.detector] min_radius_ratio)"
        )
    if args.r_max > th.max_radius or args.r_min < th.min_radius:
        return (
            f"radii must lie within [{th.min_radius}, {th.max_radius}] m "
            "([agent.detector] min_radius, max_radius)"
        )
    if args.speed > th.max_speed:
        return (
            f"--speed {args.speed} m/s is above the detector's limit of {th.max_speed} m/s "
            "([agent.detector] max_speed)"
        )
    if args.turns < th.min_turns:
        return (
            f"--turns {args.turns} is below the detector's {th.min_turns} per half "
            "([agent.detector] min_turns)"
        )
    if args.dt > 1.0:
        return f"--dt must be at most 1 s, got {args.dt}"
    if not 0 <= args.stops <= MAX_STOPS:
        return f"--stops must be 0 to {MAX_STOPS}, got {args.stops}"
    if not (math.isfinite(args.pause) and 0 < args.pause <= th.max_pause - PAUSE_MARGIN):
        return (
            f"--pause must be positive and at most {th.max_pause - PAUSE_MARGIN:g} s, got "
            f"{args.pause}: the detector ends a manoeuvre at a stop of over {th.max_pause} s "
            "([agent.detector] max_pause; braking and starting add to the time at rest)"
        )
    return None


def _rounded(values) -> list[float]:
    return [round(float(v), 6) for v in values]


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from agent.detector import ManoeuvreDetector
    from agent.robotfile import RobotFileError, load_robot
    from contract.params import model_params
    from drivers.sim.drive import commands, model_manoeuvre
    from drivers.sim.simulate import SimConfig, simulate_joints

    try:
        spec = load_robot(args.robot)
        th = spec.agent.detector
    except (RobotFileError, ValueError) as exc:
        print(f"bad robot file: {exc}", file=sys.stderr)
        return ExitCode.BAD_INPUT
    problem = _check_options(args, th)
    if problem:
        print(f"bad option: {problem}", file=sys.stderr)
        return ExitCode.BAD_INPUT

    needs = model_params(spec.model).manoeuvre
    drive = model_manoeuvre(
        spec.model, args.r_max, args.r_min, args.turns, args.speed, args.handedness,
        stops=args.stops, pause=args.pause,
    )
    cmd = commands(drive, args.dt)
    moving = np.hypot(cmd.speed, cmd.sideways)
    poses = cmd.poses()
    every = max(1, round(PATH_DT / args.dt))
    plan: dict = {
        "schema": 1,
        "robot": spec.robot_id,
        "model": spec.model,
        "parameters": spec.initial,
        "manoeuvre": {
            "r_max": args.r_max,
            "r_min": args.r_min,
            "turns": args.turns,
            "speed": args.speed,
            "handedness": args.handedness,
            "stops": args.stops,
            "pause": args.pause,
            "description": needs.description,
            "sway": needs.sway,
            "sway_period": needs.sway_period,
            "reverse": needs.reverse,
            "accel": drive.accel,
            "max_curvature_rate": drive.max_curvature_rate,
        },
        "dt": args.dt,
        "duration": float(cmd.t[-1]),
        "travel": float(np.sum(moving) * args.dt),
        "t": _rounded(cmd.t),
        "speed": _rounded(cmd.speed),
        "curvature": _rounded(cmd.curvature),
    }
    if cmd.lateral is not None:
        plan["lateral_speed"] = _rounded(cmd.lateral)
        plan["lateral_note"] = (
            "sideways speed of the robot origin (m/s, + = left) beside the forward speed; "
            "the rotation rate is speed * curvature"
        )
    if "steering" in spec.joints:  # tricycles and cars: the bicycle angle from curvature
        p = spec.initial
        real = np.arctan(p["wheelbase"] * cmd.curvature)
        if "steering_offset" in p:
            offset = np.full_like(real, p["steering_offset"])
            formula = "steering_offset"
        else:  # the offset of the direction driven
            offset = np.where(
                cmd.speed < 0.0, p["steering_offset_reverse"], p["steering_offset_forward"]
            )
            formula = "steering_offset_forward (steering_offset_reverse when speed < 0)"
        plan["steering"] = _rounded((real - offset) / p["steering_scale"])
        plan["steering_note"] = (
            "measured steering joint angle to command (rad): "
            f"(atan(wheelbase * curvature) - {formula}) / steering_scale, "
            "with the parameters above (the robot file's [initial])"
        )
    lo, hi = poses[:, :2].min(axis=0), poses[:, :2].max(axis=0)
    plan["footprint"] = {
        "frame": "robot frame at the start (x forward, y left), m; the path of the robot origin",
        "min": _rounded(lo),
        "max": _rounded(hi),
        "size": _rounded(hi - lo),
        "path_dt": every * args.dt,
        "x": _rounded(poses[::every, 0]),
        "y": _rounded(poses[::every, 1]),
    }

    # The simulator drives the plan with the robot file's values; the detector must fire.
    joints = simulate_joints(
        SimConfig(model=spec.model, truth=dict(spec.initial), drive=drive, sim_rate_hz=100.0)
    )
    detector = ManoeuvreDetector(spec.model, spec.initial, th)
    found = None
    for stamp, q in zip(joints.stamps, joints.positions, strict=True):
        found = found or detector.feed(int(stamp), q)
    found = found or detector.finish()
    if found is None:
        print("the detector does not recognise this manoeuvre; change the options", file=sys.stderr)
        return ExitCode.NOT_DETECTED
    t0 = int(joints.stamps[0])
    plan["detector_check"] = {
        "fires": True,
        "start": (found.start_ns - t0) * 1e-9,
        "end": (found.end_ns - t0) * 1e-9,
        "turn_in": found.turn_in,
        "turn_out": found.turn_out,
        "travel": found.travel,
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(plan) + "\n", encoding="utf-8")
    print(
        f"{args.output}: {plan['duration']:.0f} s, {plan['travel']:.1f} m, footprint "
        f"{plan['footprint']['size'][0]:.1f} x {plan['footprint']['size'][1]:.1f} m; "
        "the detector recognises it"
    )
    return ExitCode.OK
