"""CPU use of the NAV350 driver while it polls a fake sensor at 8 Hz (target: < 5% of a core).

Run: ``python -m bench.bench_nav350_cpu [--seconds 10] [--framing cola-a|cola-b|both]
[--log LOG.mcap]``. The fake runs in its own process (``python -m
agent.commands.fake_nav350``) replaying the sample log, or the simulator's world if the
log is missing; this process runs only the driver: ``Nav350Source`` (client thread,
parsing, clock filter, conversion to LaserScan/PoseStamped dicts) and a reader draining
it, as the recorder does. CPU = process CPU time / wall time over the measured window,
after a 1 s warm-up. Writes bench/results/nav350_cpu.json. Exit 1 above the target.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

from drivers.nav350.config import Nav350Config
from drivers.nav350.source import Nav350Source

ROOT = Path(__file__).resolve().parents[1]

TARGET_PERCENT = 5.0


def start_fake(framing: str, log: Path | None) -> tuple[subprocess.Popen, int]:
    cmd = [sys.executable, "-m", "agent.commands.fake_nav350", "--port", "0"]
    cmd += ["--framing", framing, "--clock-start-ms", str((1 << 32) - 3000)]
    if log is not None:
        cmd += ["--log", str(log)]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, text=True)
    line = proc.stdout.readline() if proc.stdout else ""
    if "listening on" not in line:
        proc.kill()
        raise SystemExit(f"fake NAV350 did not start: {line!r}")
    port = int(line.split("listening on ")[1].split()[0].rsplit(":", 1)[1])
    return proc, port


def measure(framing: str, seconds: float, log: Path | None) -> dict:
    proc, port = start_fake(framing, log)
    source = Nav350Source(Nav350Config(host="127.0.0.1", port=port, framing=framing))
    try:
        source.start()
        warm_end = time.monotonic() + 1.0
        while time.monotonic() < warm_end:
            source.read(0.2)
        before = source.stats().get("scans", 0)
        wall0, cpu0 = time.perf_counter(), time.process_time()
        messages = 0
        while time.perf_counter() - wall0 < seconds:
            messages += len(source.read(0.5))
        wall = time.perf_counter() - wall0
        cpu = time.process_time() - cpu0
        stats = source.stats()
    finally:
        source.stop()
        proc.terminate()
        proc.wait(5.0)
    scans = stats.get("scans", 0) - before
    return {
        "framing": framing,
        "seconds": round(wall, 3),
        "cpu_seconds": round(cpu, 4),
        "cpu_percent_of_one_core": round(100.0 * cpu / wall, 2),
        "scans": scans,
        "rate_hz": round(scans / wall, 2),
        "messages": messages,
        "ms_cpu_per_scan": round(1000.0 * cpu / max(scans, 1), 3),
        "driver_stats": stats,
    }


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--framing", choices=["cola-a", "cola-b", "both"], default="both")
    p.add_argument("--log", type=Path, default=None,
                   help="an MCAP log whose scans the fake serves (default: its simulated world)")
    args = p.parse_args()
    framings = ["cola-a", "cola-b"] if args.framing == "both" else [args.framing]
    results = [measure(f, args.seconds, args.log) for f in framings]
    source = str(args.log) if args.log else "simulated world"
    for r in results:
        print(
            f"{r['framing']}: {r['cpu_percent_of_one_core']:.2f}% of one core while polling at "
            f"{r['rate_hz']:.2f} Hz ({r['scans']} scans in {r['seconds']:.1f} s, "
            f"{r['ms_cpu_per_scan']:.2f} ms CPU per scan; source: {source})"
        )
    out = ROOT / "bench" / "results" / "nav350_cpu.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(
        json.dumps(
            {"benchmark": "nav350_cpu", "target_percent": TARGET_PERCENT, "results": results},
            indent=1,
        )
        + "\n"
    )
    worst = max(r["cpu_percent_of_one_core"] for r in results)
    ok = worst < TARGET_PERCENT and all(r["rate_hz"] > 7.5 for r in results)
    print(f"{'PASS' if ok else 'FAIL'}: worst {worst:.2f}% (target < {TARGET_PERCENT}%)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
