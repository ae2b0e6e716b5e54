"""Fleet service under N robots: ``python -m bench.bench_fleet --robots N [--seconds 60]``.

Processes, loopback only: ``selfcal router``; ``selfcal fleet`` (SQLite) as a client of it;
``bench/fleet_load.py`` playing N robots through the router (status 1 Hz, liveliness,
calibrations, drift events, robots coming and going, in the agent's schema). While the load
runs, this process times the dashboard and the API (``/``, ``/api/robots``, ``/api/alerts``,
a robot's page data; each answer computed afresh) and samples the service's CPU and memory
from /proc.

Figures: calibration and drift events lost (made by the robots but not in the database
once everyone is back and the backfill is done: must be 0), status lag p50/p99 (the
status's ``time`` to its commit, measured by the service), HTTP response times, service and
router CPU (% of one core) and peak RSS, database size, and the database size per robot-day
(see ``robot_day_bytes``). Writes bench/results/fleet_N.json. Exit 1 when anything is lost.
"""

from __future__ import annotations

import argparse
import json
import os
import sqlite3
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path
from typing import Any

from agent.rig import free_port

ROOT = Path(__file__).resolve().parents[1]

RESULTS = ROOT / "bench" / "results"
TICKS = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICKS


def memory_mib(pid: int) -> dict[str, float]:
    out = {}
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        key, _, value = line.partition(":")
        if key in ("VmRSS", "VmHWM"):
            out[key] = int(value.split()[0]) / 1024
    return out


def fetch_ms(url: str) -> float:
    t0 = time.perf_counter()
    with urllib.request.urlopen(url, timeout=60) as r:
        r.read()
    return (time.perf_counter() - t0) * 1e3


def http_times(base: str, robot: str, repeat: int, gap: float) -> dict[str, dict[str, float]]:
    """p50 and max of ``repeat`` GETs of each page; ``gap`` s apart, so that every answer is
    computed afresh (the service shares a fleet summary for 1 s between dashboards)."""
    paths = ["/", "/api/robots", "/api/alerts", f"/robots/{robot}", f"/api/robots/{robot}",
             f"/api/robots/{robot}/calibrations"]
    out = {}
    for path in paths:
        times = []
        for _ in range(repeat):
            times.append(fetch_ms(base + path))
            time.sleep(gap)
        times.sort()
        out[path] = {"p50_ms": round(statistics.median(times), 1),
                     "max_ms": round(times[-1], 1)}
    return out


def robot_day_bytes(db: Path, robots: int, status_every_s: float,
                    calibrations_per_robot_day: float = 4.0) -> dict[str, float]:
    """Bytes a robot adds per day: measured bytes per stored row (the checkpointed file over
    its rows' JSON, indexes and free page space included) times the rows a day brings:
    86400 / ``status_every_s`` status samples and ``calibrations_per_robot_day`` entries."""
    con = sqlite3.connect(db)
    try:
        con.execute("PRAGMA wal_checkpoint(TRUNCATE)")
        status_rows, status_text = con.execute(
            "select count(*), coalesce(sum(length(body)), 0) from status_history").fetchone()
        cal_rows, cal_text = con.execute(
            "select count(*), coalesce(sum(length(body)), 0) from calibrations").fetchone()
        drift_text = con.execute("select coalesce(sum(length(body)), 0) from drift").fetchone()[0]
    finally:
        con.close()
    size = db.stat().st_size  # the WAL is checkpointed into it and truncated
    overhead = size / max(1, status_text + cal_text + drift_text)
    per_status = overhead * status_text / max(1, status_rows)
    per_cal = overhead * cal_text / max(1, cal_rows)
    per_day = per_status * 86400 / status_every_s + per_cal * calibrations_per_robot_day
    return {"file_bytes": size, "robots": robots, "overhead_factor": round(overhead, 2),
            "bytes_per_status_row": round(per_status), "bytes_per_calibration": round(per_cal),
            "status_every_s": status_every_s,
            "calibrations_per_robot_day": calibrations_per_robot_day,
            "bytes_per_robot_day": round(per_day)}


def stored(db: Path) -> tuple[set[tuple[str, str]], set[tuple[str, str]]]:
    con = sqlite3.connect(db)
    try:
        cals = {(r, i) for r, i in con.execute("select robot, id from calibrations")}
        drifts = {(r, k) for r, k in con.execute("select robot, key from drift")}
    finally:
        con.close()
    return cals, drifts


def wait_http(url: str, proc: subprocess.Popen, timeout: float = 120) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"exited {proc.returncode}")
        try:
            fetch_ms(url)
            return
        except OSError:
            time.sleep(0.3)
    raise RuntimeError(f"{url} did not answer")


def run(args: argparse.Namespace, work: Path) -> dict[str, Any]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop("ZENOH_CONFIG", None)
    endpoint, http = f"tcp/127.0.0.1:{free_port()}", f"127.0.0.1:{free_port()}"
    db, out = work / "fleet.sqlite", work / "load.json"
    procs: list[subprocess.Popen] = []

    def start(cmd: list[str], **kw: Any) -> subprocess.Popen:
        procs.append(subprocess.Popen(cmd, env=env, cwd=ROOT, **kw))
        return procs[-1]

    selfcal = [sys.executable, "-m", "agent.cli"]
    try:
        router = start([*selfcal, "router", "--listen", endpoint], stdout=subprocess.PIPE,
                       text=True)
        assert router.stdout is not None and "listening" in router.stdout.readline()
        service = start([*selfcal, "fleet", "--connect", endpoint, "--db", str(db), "--http",
                         http, "--status-every", str(args.status_every), "--log-level",
                         "warning"], stderr=open(work / "fleet.log", "w"))  # noqa: SIM115
        wait_http(f"http://{http}/api/stats", service)
        load = start([sys.executable, "-m", "bench.fleet_load", "--connect",
                      endpoint, "--robots", str(args.robots), "--seconds", str(args.seconds),
                      "--out", str(out)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                     text=True)
        assert load.stdout is not None and load.stdout.readline().strip() == "ready"
        t0, cpu0, rcpu0 = time.monotonic(), cpu_seconds(service.pid), cpu_seconds(router.pid)
        time.sleep(args.seconds * 0.2)
        times = http_times(f"http://{http}", "bot-0000", args.http_repeat, gap=1.1)
        assert load.stdout.readline().strip() == "done"
        wall = time.monotonic() - t0
        cpu = (cpu_seconds(service.pid) - cpu0) / wall * 100
        router_cpu = (cpu_seconds(router.pid) - rcpu0) / wall * 100
        mem = memory_mib(service.pid)
        made = json.loads(out.read_text())
        want_cals = {tuple(x) for x in made["calibrations_made"]}
        want_drift = {tuple(x) for x in made["drifts"]}
        settle = time.monotonic()
        while time.monotonic() - settle < args.settle:
            cals, drifts = stored(db)
            if want_cals <= cals and want_drift <= drifts:
                break
            time.sleep(1.0)
        settled_s = time.monotonic() - settle
        with urllib.request.urlopen(f"http://{http}/api/stats", timeout=60) as r:
            stats = json.loads(r.read())
        load.communicate("stop\n", timeout=60)
        service.terminate()
        service.wait(60)
        cals, drifts = stored(db)
        return {
            "robots": args.robots, "seconds": round(made["seconds"], 1),
            "status_puts": made["status_puts"],
            "calibrations_published": made["calibrations_published"],
            "calibrations_made": len(want_cals), "calibrations_lost": len(want_cals - cals),
            "drift_published": len(want_drift), "drift_lost": len(want_drift - drifts),
            "settle_s": round(settled_s, 1),
            "status_lag_s": stats["ingest"]["status_lag_s"],
            "bad_payloads": stats["ingest"]["bad"], "heard": stats["ingest"]["heard"],
            "backfill": stats["ingest"]["backfill"],
            "http": times, "service_cpu_percent": round(cpu, 1),
            "router_cpu_percent": round(router_cpu, 1),
            "service_rss_mib": round(mem.get("VmRSS", 0), 1),
            "service_peak_rss_mib": round(mem.get("VmHWM", 0), 1),
            "database": robot_day_bytes(db, args.robots, 60.0),
            "measured_with_status_every_s": args.status_every,
            "cores": os.cpu_count(), "load_average": os.getloadavg(),
        }
    finally:
        for proc in reversed(procs):
            if proc.poll() is None:
                proc.kill()
                proc.wait(10)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--robots", type=int, default=100)
    p.add_argument("--seconds", type=float, default=60.0)
    p.add_argument("--status-every", type=float, default=10.0,
                   help="the service's downsampling during the run (more rows to measure)")
    p.add_argument("--settle", type=float, default=120.0,
                   help="seconds to wait for the backfill after the load stops")
    p.add_argument("--http-repeat", type=int, default=6,
                   help="GETs of each page, 1.1 s apart, from 20 %% into the run")
    args = p.parse_args()
    with tempfile.TemporaryDirectory(prefix="selfcal-bench-fleet-") as tmp:
        result = run(args, Path(tmp))
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / f"fleet_{args.robots}.json").write_text(json.dumps(result, indent=2))
    print(json.dumps(result, indent=2))
    lost = result["calibrations_lost"] + result["drift_lost"]
    print(f"{'PASS' if lost == 0 else 'FAIL'}: {lost} events lost")
    return 0 if lost == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
