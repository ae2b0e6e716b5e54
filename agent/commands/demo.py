"""`selfcal demo`: a whole simulated robot calibrating itself, watched over Zenoh.

The simulator drives ordinary motion then the calibration manoeuvre into a log; a virtual
robot plays it in real time as a NAV350 and a CAN bus on loopback (one clock); the agent
runs as its own process, records, detects the manoeuvre, calibrates in the background and
publishes the result over Zenoh, where this command receives it and prints it beside the
simulator's ground truth, with the plots.
"""

from __future__ import annotations

import argparse
import json
import queue
import shutil
import sys
import time
from pathlib import Path
from typing import Any

from agent.commands import documented_parser
from agent.states import ExitCode

DEFAULT_LISTEN = "tcp/127.0.0.1:7447"


def register(sub: argparse._SubParsersAction) -> None:
    p = documented_parser(
        sub, "demo", "a simulated robot calibrating itself end to end (fakes, agent, Zenoh)",
        __doc__,
    )
    p.add_argument(
        "--output-dir", type=Path, default=Path("out/demo"),
        help="where the log, state, result and plots go (default: out/demo)",
    )
    p.add_argument(
        "--zenoh-listen", default=DEFAULT_LISTEN,
        help=f"the demo agent's Zenoh endpoint (default: {DEFAULT_LISTEN})",
    )
    p.add_argument("--seed", type=int, default=1, help="simulation seed (default: 1)")
    p.add_argument(
        "--timeout", type=float, default=300.0,
        help="give up after this many seconds (default: 300)",
    )
    p.set_defaults(func=run)


def _say(text: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {text}", flush=True)


def _progress_text(status: dict[str, Any]) -> str:
    progress = status.get("progress") or {}
    message = progress.get("message") or ""
    return f"{status.get('state')}" + (f": {message}" if message else "")


def run(args: argparse.Namespace) -> int:
    from agent import rig
    from drivers.sim.truth import load_truth

    if args.timeout <= 0:
        print("selfcal: bad input: --timeout must be positive", file=sys.stderr)
        return ExitCode.BAD_INPUT
    out = args.output_dir.resolve()
    state = out / "state"
    for stale in (state, out / "report"):
        shutil.rmtree(stale, ignore_errors=True)
    out.mkdir(parents=True, exist_ok=True)

    _say("simulating a tricycle robot: ordinary driving, then the calibration manoeuvre")
    sim = rig.simulate_demo(out / "sim", seed=args.seed)
    truth = load_truth(sim["truth"])
    robot_child, info = rig.start_fake_robot(sim["log"], sim["robot"], out)
    children = [robot_child]
    watcher = None
    try:
        robot = rig.agent_robot_file(
            sim["robot"], out / "demo.robot.toml",
            nav350_port=info["nav350_port"], can_port=info["can_port"],
            state_dir=state, listen=args.zenoh_listen,
        )
        length = info["end_at"] - info["start_at"]
        _say(
            f"virtual robot: NAV350 on 127.0.0.1:{info['nav350_port']}, CAN (socketcand) on "
            f"127.0.0.1:{info['can_port']}; the drive lasts {length:.0f} s"
        )
        agent = rig.start_agent(robot, state, out)
        children.append(agent)
        watcher = rig.Watcher("demo", args.zenoh_listen, timeout=30.0)
        _say(f"agent started (pid {agent.proc.pid}); watching selfcal/demo/** on "
             f"{args.zenoh_listen}")
        entry = _follow(watcher, agent, args.timeout)
    finally:
        if watcher is not None:
            watcher.close()
        codes = {c.name: c.stop() for c in reversed(children)}
    if entry is None:
        print(f"no calibration result within {args.timeout:g} s; see {out / 'agent.out'}",
              file=sys.stderr)
        return ExitCode.REFUSED
    return _report(entry, sim, truth, out, codes)


def _follow(watcher: Any, agent: Any, timeout: float) -> dict[str, Any] | None:
    """Print state changes until a calibration entry arrives; the entry or None."""
    deadline = time.monotonic() + timeout
    last = None
    while time.monotonic() < deadline:
        if not agent.alive():
            _say(f"the agent exited ({agent.proc.returncode}):\n{agent.tail()}")
            return None
        try:
            kind, body = watcher.events.get(timeout=0.5)
        except queue.Empty:
            continue
        if kind == "alive":
            _say("agent is alive on Zenoh" if body else "agent vanished from Zenoh")
        elif kind == "status" and isinstance(body, dict):
            text = _progress_text(body)
            if text != last and (body.get("state") != (last or "").split(":")[0]
                                 or body.get("state") == "calibrating"):
                _say(f"status: {text}")
            last = text
        elif kind == "calibration" and isinstance(body, dict):
            return body
    return None


def _report(
    entry: dict[str, Any],
    sim: dict[str, Path],
    truth: dict[str, float],
    out: Path,
    codes: dict[str, int],
) -> int:
    """Print the result beside the truth, keep its JSON and plots; the exit code."""
    from agent.robotfile import load_robot
    from contract.params import human_unit
    from drivers.sim.truth import TOLERANCE, errors, table

    spec = load_robot(sim["robot"])
    verdict = "ACCEPTED and applied" if entry.get("accepted") else "REJECTED"
    _say(f"calibration {entry.get('id')} ({entry.get('trigger')}): {verdict}")
    for reason in entry.get("reasons") or []:
        print(f"  reason: {reason}")
    result_path = out / "result.json"
    result_path.write_text(json.dumps(entry, indent=2) + "\n", encoding="utf-8")
    params = entry.get("parameters") or {}
    sigma = entry.get("uncertainty") or {}
    print(f"\n{'parameter':18s} {'initial':>12s} {'calibrated':>12s} {'sigma':>9s} {'truth':>12s}")
    for name in spec.estimated:
        factor, unit = human_unit(name)
        s = sigma.get(name)
        value = params.get(name, float("nan"))
        print(
            f"{name:18s} {spec.initial[name] * factor:12.4f} {value * factor:12.4f}"
            f" {(s or float('nan')) * factor:9.4f} {truth[name] * factor:12.4f} {unit}"
        )
    ok = False
    if params:
        errs = errors(params, truth, list(spec.estimated))
        print("\nagainst the simulator's ground truth:")
        print(table(errs))
        ok = all(abs(e) <= TOLERANCE[n] for n, e in errs.items())
    report = entry.get("report")
    if report and Path(report).is_dir():
        shutil.copytree(report, out / "report", dirs_exist_ok=True)
        print("\nplots: " + ", ".join(str(p) for p in sorted((out / "report").glob("*.png"))))
    print(f"result: {result_path}; agent state and logs: {out / 'state'}")
    if codes.get("agent") != 0:
        print(f"the agent exited with {codes.get('agent')}", file=sys.stderr)
        return ExitCode.REFUSED
    return 0 if entry.get("accepted") and ok else 1
