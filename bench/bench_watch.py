"""The drift watch's cost: the worker's CPU share and the recorder's latency while watching.

Run: ``python -m bench.bench_watch [--seconds 120]``. The ordinary drive (shunting,
circles of 2 m and 1.2 m one way, straights, a person walking by) is played by
``selfcal fake-robot`` and recorded by ``selfcal agent``, each its own process on loopback,
twice: with ``[agent.watch] mode = "off"``, then with the default watch (``propose``).
For each run, over ``--seconds`` s of driving from the first window due on: the agent's
own CPU share and its reaped children's (the watch workers: ``cutime + cstime`` of
/proc/PID/stat), in % of one core;
the windows judged and their verdicts; the recorder's driver-to-disk latency (p50, p99,
max in ms, from the agent's status over Zenoh) and its drops. Exit 1 when anything was
dropped, the recorder's p99 reaches 100 ms while watching, or the watch judged nothing.
Writes bench/results/watch.json.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

from agent import rig
from drivers.sim import drive as legs
from drivers.sim.simulate import REFERENCE, SimConfig, simulate, write

ROOT = Path(__file__).resolve().parents[1]

P99_LIMIT_MS = 100.0
WARM_UP_S = 60.0  # the default window_s: no window is due before
TICK = os.sysconf("SC_CLK_TCK")


def cpu_s(pid: int) -> tuple[float, float]:
    """(own, reaped children's) CPU seconds of process ``pid``."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    utime, stime, cutime, cstime = (int(v) for v in fields[11:15])
    return (utime + stime) / TICK, (cutime + cstime) / TICK


def run(work: Path, sim: dict, mode: str, seconds: float) -> dict:
    fake, info = rig.start_fake_robot(sim["log"], sim["robot"], work, start_in_s=6.0)
    endpoint = f"tcp/127.0.0.1:{rig.free_port()}"
    state = work / "state"
    robot = rig.agent_robot_file(
        sim["robot"], work / "agent.toml", nav350_port=info["nav350_port"],
        can_port=info["can_port"], state_dir=state, listen=endpoint,
        extra=f'[agent.watch]\nmode = "{mode}"\n',
    )
    agent = rig.start_agent(robot, state, work)
    watcher = None
    try:
        watcher = rig.Watcher("bench", endpoint, timeout=60.0)
        # Measure once the first window is due: from then on the watch runs at its pace.
        time.sleep(max(0.0, info["start_at"] + WARM_UP_S - time.time()))
        own0, kids0 = cpu_s(agent.proc.pid)
        t0 = time.monotonic()
        time.sleep(seconds)
        own1, kids1 = cpu_s(agent.proc.pid)
        wall = time.monotonic() - t0
        status = watcher.query("selfcal/bench/status")
        windows = (watcher.query("selfcal/bench/watch?limit=1000") or {}).get("windows", [])
    finally:
        if watcher is not None:
            watcher.close()
        agent.stop()
        fake.stop()
    rec = status["recorder"]
    verdicts: dict[str, int] = {}
    for w in windows:
        verdicts[w["verdict"]] = verdicts.get(w["verdict"], 0) + 1
    return {
        "mode": mode,
        "seconds": wall,
        "agent_cpu_pct": 100.0 * (own1 - own0) / wall,
        "worker_cpu_pct": 100.0 * (kids1 - kids0) / wall,
        "windows": verdicts,
        "latency_ms": rec["latency_ms"],
        "dropped": sum(rec["dropped"].values()),
        "written": sum(rec["counts"].values()),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=120.0, help="per run (default 120)")
    args = parser.parse_args(argv)
    if not 30.0 <= args.seconds <= 3600.0:
        print("bench_watch: --seconds must be in 30..3600", file=sys.stderr)
        return 2

    loops = int((WARM_UP_S + args.seconds) // 99) + 2
    with tempfile.TemporaryDirectory(prefix="bench-watch-") as tmp:
        truth = dict(REFERENCE["tricycle"]["initial"])
        config = SimConfig(seed=7, drive=legs.ordinary_driving(loops), people=1, truth=truth)
        sim = write(simulate(config), Path(tmp) / "sim", "bench")
        runs = [run(Path(tmp) / mode, sim, mode, args.seconds) for mode in ("off", "propose")]
    print(f"{'watch':10s} {'agent %':>8s} {'worker %':>9s} {'p50 ms':>7s} {'p99 ms':>7s} "
          f"{'max ms':>7s} {'dropped':>8s}  windows")
    for r in runs:
        lat = r["latency_ms"]
        print(f"{r['mode']:10s} {r['agent_cpu_pct']:8.1f} {r['worker_cpu_pct']:9.1f} "
              f"{lat['p50']:7.1f} {lat['p99']:7.1f} {lat['max']:7.1f} {r['dropped']:8d}  "
              f"{r['windows']}")
    out = ROOT / "bench" / "results" / "watch.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"runs": runs}, indent=1) + "\n")
    watching = runs[1]
    judged = sum(n for v, n in watching["windows"].items() if v != "insufficient")
    ok = (all(r["dropped"] == 0 for r in runs) and judged > 0
          and watching["latency_ms"]["p99"] < P99_LIMIT_MS)
    print("OK" if ok else "FAIL", f"(p99 limit {P99_LIMIT_MS:g} ms, {judged} windows judged)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
