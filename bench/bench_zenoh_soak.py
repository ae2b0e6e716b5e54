"""Soak: the agent recording the demo drive under 50 Zenoh subscribers and 10 Hz of queries.

Run: ``python -m bench.bench_zenoh_soak [--seconds 60]``. The demo drive is simulated into a
temporary directory; ``selfcal fake-robot`` plays it (NAV350 + CAN on loopback) and
``selfcal agent`` records it, each its own process, as in ``agent/rig.py``. This process
follows the agent over Zenoh (one session: its status and calibration puts, and a 1 Hz
probe query of its status) and samples its RSS (``/proc/PID/status`` VmRSS) every second.

Two phases of ``--seconds`` each, back to back, after a warm-up:

- baseline: no load;
- load: a separate load process opens ``--sessions`` client sessions with
  ``--subscribers`` subscribers on ``selfcal/R/**`` spread over them, and queries at
  ``--rate`` Hz in total (status, calibration, calibration/history, and one in 20 a bad
  trigger that must be refused: not JSON, an unknown action, a negative window, an
  unknown id). The drive is timed so that the manoeuvre ends a few seconds into the load
  phase: its automatic calibration runs under load; then (or at 60 % of the phase at the
  latest) this process triggers ``{"action": "calibrate", "seconds": 30}``, a second one.

Figures per phase, from the agent's own status (differences of its cumulative counters
between the last status before and the last status at the end of the phase): messages
recorded per second by topic, messages dropped (recorder dropped + invalid, drivers'
``queue_dropped``), the drivers' ``rate_hz``, the recorder's driver-to-disk p99 latency
(from its ``latency_hist_ms``: an upper bound to 5 ms), query latency p50/p99 and the
fraction answered (within 2 s), and RSS start/end/slope (least squares, MiB per minute).

PASS when, in the load phase: nothing dropped; every topic recorded at its baseline rate
(within 2 %); recorder p99 < 100 ms; every query answered, every bad trigger refused; every
subscriber got every status put; the RSS slope is under ``--rss-slope`` (default 1 MiB/min,
see docs/agent.md for why); the agent exits 0 on SIGTERM. Exit 1 on FAIL. Writes
bench/results/zenoh_soak.json. Every child is killed in ``finally``. Loopback only.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import queue
import subprocess
import sys
import tempfile
import threading
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from agent import rig
from agent.latency import histogram_percentile, latency_summary
from bench.soak_load import QUERY_TIMEOUT_S

ROOT = Path(__file__).resolve().parents[1]

ROBOT = "soak"
WARMUP_S = 5.0  # s of recording before the baseline starts
LOAD_LEAD_S = 5.0  # s into the load phase at which the manoeuvre should end
DETECT_BEFORE_END_S = 2.5  # the demo drive ends with a 2 s stop: detection ~2.5 s before
RATE_TOLERANCE = 0.02
P99_LIMIT_MS = 100.0
# ---------------------------------------------------------------------------- the bench


def rss_kib(pid: int) -> int | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


class Follower:
    """The bench's own view: every status and calibration put (receipt time, body)."""

    def __init__(self, watcher: rig.Watcher) -> None:
        self.watcher = watcher
        self.statuses: list[tuple[float, dict]] = []
        self.calibrations: list[tuple[float, dict]] = []
        self.lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                kind, body = self.watcher.events.get(timeout=0.2)
            except queue.Empty:
                continue
            if not isinstance(body, dict):
                continue
            with self.lock:
                if kind == "status":
                    self.statuses.append((time.monotonic(), body))
                elif kind == "calibration":
                    self.calibrations.append((time.monotonic(), body))

    def latest(self) -> dict | None:
        with self.lock:
            return self.statuses[-1][1] if self.statuses else None

    def between(self, t0: float, t1: float) -> list[dict]:
        with self.lock:
            return [b for t, b in self.statuses if t0 <= t < t1]

    def last_before(self, t: float) -> dict | None:
        with self.lock:
            before = [b for tt, b in self.statuses if tt < t]
        return before[-1] if before else None

    def close(self) -> None:
        self._stop.set()
        self._thread.join()


def _time(status: dict) -> float:
    return datetime.fromisoformat(status["time"]).timestamp()


def _sum(mapping: dict | None) -> int:
    return int(sum((mapping or {}).values()))


def _queue_dropped(status: dict) -> int:
    return sum(int((d.get("stats") or {}).get("queue_dropped", 0))
               for d in status["drivers"].values())


def _percentiles(values: list[float]) -> dict[str, float | None]:
    """``latency_summary`` of latencies in s."""
    return latency_summary(np.array(values, dtype=float) * 1e3)


def phase_figures(follower: Follower, t0: float, t1: float, rss: list[tuple[float, int]],
                  probes: list[tuple[float, float | None]]) -> dict[str, Any]:
    """The agent's figures between monotonic t0 and t1 (status snapshots at the edges)."""
    first, last = follower.last_before(t0), follower.last_before(t1)
    if first is None or last is None:
        raise RuntimeError("no status from the agent at a phase's edge")
    span = _time(last) - _time(first)
    r0, r1 = first["recorder"], last["recorder"]
    topics = sorted(set(r1["counts"]) | set(r0["counts"]))
    rates = {t: (r1["counts"].get(t, 0) - r0["counts"].get(t, 0)) / span for t in topics}
    hist = {k: n - r0.get("latency_hist_ms", {}).get(k, 0)
            for k, n in r1.get("latency_hist_ms", {}).items()}
    recorder_dropped = (_sum(r1["dropped"]) + _sum(r1["invalid"])
                        - _sum(r0["dropped"]) - _sum(r0["invalid"]))
    queue_dropped = _queue_dropped(last) - _queue_dropped(first)
    inside = follower.between(t0, t1)
    driver_rates = {name: float(np.mean([s["drivers"][name]["rate_hz"] for s in inside]))
                    for name in last["drivers"]} if inside else {}
    samples = [(t, kib) for t, kib in rss if t0 <= t <= t1]
    ts = np.array([t for t, _ in samples]) - t0
    mib = np.array([kib for _, kib in samples]) / 1024.0
    slope = float(np.polyfit(ts, mib, 1)[0] * 60.0) if len(samples) >= 3 else float("nan")
    probe = [lat for t, lat in probes if t0 <= t < t1]
    states = sorted({s["state"] for s in inside})
    return {
        "span_s": span,
        "recorded_per_s": rates,
        "recorder_dropped": recorder_dropped,
        "queue_dropped": queue_dropped,
        "write_failures": r1["write_failures"] - r0["write_failures"],
        "driver_rate_hz": driver_rates,
        "recorder_p99_ms": histogram_percentile(hist, 0.99),
        "recorder_p50_ms": histogram_percentile(hist, 0.5),
        "recorder_samples": sum(hist.values()),
        "rss_mib": {"start": float(mib[0]), "end": float(mib[-1]), "max": float(mib.max()),
                    "slope_per_min": slope} if samples else None,
        "probe": {"sent": len(probe), "answered": sum(lat is not None for lat in probe),
                  **_percentiles([lat for lat in probe if lat is not None])},
        "states": states,
        "statuses_seen": len(inside),
    }


def load_figures(report: dict[str, Any], statuses: int) -> dict[str, Any]:
    by_kind: dict[str, dict[str, Any]] = {}
    for kind, _, latency, good in report["results"]:
        k = by_kind.setdefault(kind, {"sent": 0, "answered": 0, "correct": 0, "lat": []})
        k["sent"] += 1
        k["answered"] += latency is not None
        k["correct"] += good
        if latency is not None:
            k["lat"].append(latency)
    every = [lat for _, _, lat, _ in report["results"] if lat is not None]
    sent = len(report["results"])
    status_counts = [r.get("status", 0) for r in report["received"]]
    return {
        "queries": sent,
        "answered": len(every),
        "answered_fraction": len(every) / sent if sent else 0.0,
        "correct": sum(g for *_, g in report["results"]),
        "latency_ms": _percentiles(every),
        "by_kind": {k: {**{n: v for n, v in d.items() if n != "lat"}, **_percentiles(d["lat"])}
                    for k, d in by_kind.items()},
        "subscribers": len(report["received"]),
        "status_per_subscriber": {"min": min(status_counts, default=0),
                                  "max": max(status_counts, default=0),
                                  "bench_saw": statuses},
        "errors": report["errors"],
    }


def _arguments(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="per phase (default 60)")
    parser.add_argument("--subscribers", type=int, default=50)
    parser.add_argument("--sessions", type=int, default=5)
    parser.add_argument("--rate", type=float, default=10.0, help="queries per second in all")
    parser.add_argument("--rss-slope", type=float, default=1.0, help="MiB/min (default 1)")
    args = parser.parse_args(argv)
    if not (5 <= args.seconds <= 600 and 1 <= args.subscribers <= 500
            and 1 <= args.sessions <= args.subscribers and 0.5 <= args.rate <= 100):
        parser.error("out of bounds: --seconds 5..600, --subscribers 1..500, "
                     "--sessions 1..subscribers, --rate 0.5..100")
    return args


class Soak:
    """One soak run: the fake robot and the agent, the follower, the load process; the
    RSS samples, the probes and the result as they come. ``close`` kills what is left."""

    def __init__(self, args: argparse.Namespace, tmp: Path) -> None:
        self.args, self.tmp, self.n = args, tmp, args.seconds
        self.children: list[rig.Child] = []
        self.watcher: rig.Watcher | None = None
        self.follower: Follower | None = None
        self.load: subprocess.Popen | None = None
        self.rss: list[tuple[float, int]] = []
        self.probes: list[tuple[float, float | None]] = []
        self.sampling = threading.Event()
        self.endpoint = f"tcp/127.0.0.1:{rig.free_port()}"
        self.result: dict[str, Any] = {
            "seconds": self.n, "subscribers": args.subscribers, "sessions": args.sessions,
            "rate_hz": args.rate, "machine": f"{platform.machine()}, {os.cpu_count()} cores",
            "date": datetime.now(UTC).isoformat(timespec="seconds")}

    def start(self) -> rig.Child:
        """The drive and the agent, timed so that the manoeuvre ends early in the load
        phase; returns the agent once it records."""
        sim = rig.simulate_demo(self.tmp / "sim", name=ROBOT, seed=1)
        boot = 2.0 + WARMUP_S  # agent launch -> baseline start, about
        # The manoeuvre's end (detection) about LOAD_LEAD_S into the load phase.
        detect_after = 88.6  # s from the drive's start (measured; refined below)
        lead = max(3.0, boot + self.n + LOAD_LEAD_S - detect_after)
        fake, info = rig.start_fake_robot(sim["log"], sim["robot"], self.tmp, start_in_s=lead)
        self.children.append(fake)
        detect_at = info["end_at"] - DETECT_BEFORE_END_S  # epoch
        launch_at = detect_at - (boot + self.n + LOAD_LEAD_S)
        state = self.tmp / "state"
        robot = rig.agent_robot_file(
            sim["robot"], self.tmp / "agent.toml", nav350_port=info["nav350_port"],
            can_port=info["can_port"], state_dir=state, listen=self.endpoint)
        wait = launch_at - time.time()
        if wait > 0:
            print(f"waiting {wait:.0f} s for the drive to reach the agent's start", flush=True)
            time.sleep(wait)
        agent = rig.start_agent(robot, state, self.tmp)
        self.children.append(agent)
        threading.Thread(target=self._sample_rss, args=(agent.proc.pid,), daemon=True).start()
        self.watcher = rig.Watcher(ROBOT, self.endpoint, timeout=30.0)
        self.follower = Follower(self.watcher)
        deadline = time.monotonic() + 30.0
        while (s := self.follower.latest()) is None or s.get("state") != "recording":
            if time.monotonic() > deadline or not agent.alive():
                raise RuntimeError(f"the agent does not record: {agent.tail()}")
            time.sleep(0.2)
        time.sleep(WARMUP_S)
        return agent

    def _sample_rss(self, pid: int) -> None:
        while not self.sampling.wait(1.0):
            kib = rss_kib(pid)
            if kib is not None:
                self.rss.append((time.monotonic(), kib))

    def probe_until(self, t_end: float, during_load: bool) -> None:
        """1 Hz status probe; in the load phase also the technician's trigger."""
        assert self.watcher is not None and self.follower is not None
        watcher, follower = self.watcher, self.follower
        triggered = False
        load_start = time.monotonic()
        while time.monotonic() < t_end:
            t = time.monotonic()
            t0 = time.perf_counter()
            body = watcher.query(watcher.keys.status, timeout=QUERY_TIMEOUT_S)
            self.probes.append((t, time.perf_counter() - t0 if body is not None else None))
            if during_load and not triggered:
                with follower.lock:
                    auto_done = any(c.get("trigger") == "manoeuvre"
                                    for _, c in follower.calibrations)
                if auto_done or t - load_start > 0.6 * self.n:
                    sent = time.monotonic()
                    reply = watcher.query(watcher.keys.trigger, json.dumps(
                        {"action": "calibrate", "seconds": 30}).encode(), timeout=5.0)
                    self.result["trigger"] = {"at_s": sent - load_start, "reply": reply}
                    print(f"trigger at {sent - load_start:.0f} s into the load: "
                          f"{reply}", flush=True)
                    triggered = True
            time.sleep(max(0.0, t + 1.0 - time.monotonic()))

    def start_load(self) -> Path:
        """The load process (``bench.soak_load``), ready; where its report will be."""
        args = self.args
        cfg = {"endpoint": self.endpoint, "robot": ROBOT, "seconds": self.n,
               "subscribers": args.subscribers, "sessions": args.sessions, "rate": args.rate}
        out = self.tmp / "load.json"
        self.load = subprocess.Popen(
            [sys.executable, "-m", "bench.soak_load", json.dumps(cfg), str(out)],
            stdout=subprocess.PIPE, text=True, cwd=ROOT)
        assert self.load.stdout is not None
        if self.load.stdout.readline().strip() != "ready":
            raise RuntimeError("the load process did not start")
        print(f"load: {args.subscribers} subscribers over {args.sessions} sessions, "
              f"{args.rate:g} queries/s, {self.n:.0f} s", flush=True)
        return out

    def figures(self, b0: float, b1: float, l0: float, l1: float, report: dict[str, Any]) -> None:
        """The two phases' figures, the calibrations and the RSS series into the result."""
        assert self.follower is not None
        follower, result = self.follower, self.result
        result["baseline"] = phase_figures(follower, b0, b1, self.rss, self.probes)
        result["load"] = phase_figures(follower, l0, l1, self.rss, self.probes)
        result["load"]["queries"] = load_figures(
            report, sum(1 for _ in follower.between(l0, l1)))
        with follower.lock:
            result["calibrations"] = [
                {"at_s": t - l0, "trigger": c.get("trigger"), "accepted": c.get("accepted"),
                 "reasons": c.get("reasons"), "elapsed_s": c.get("elapsed_s")}
                for t, c in follower.calibrations]
        # The whole run's RSS (after the warm-up) for the docs.
        result["rss_series_mib"] = [(round(t - b0, 1), round(kib / 1024, 2))
                                    for t, kib in self.rss]

    def close_clients(self) -> None:
        """This process's Zenoh follower and watcher (before the agent stops)."""
        if self.follower is not None:
            self.follower.close()
            self.follower = None
        if self.watcher is not None:
            self.watcher.close()
            self.watcher = None

    def close(self) -> None:
        self.sampling.set()
        if self.load is not None and self.load.poll() is None:
            self.load.kill()
            self.load.wait()
        self.close_clients()
        for child in reversed(self.children):
            child.kill()


def main(argv: list[str] | None = None) -> int:
    args = _arguments(argv)
    n = args.seconds
    with tempfile.TemporaryDirectory(prefix="selfcal-soak-") as tmp_name:
        soak = Soak(args, Path(tmp_name))
        try:
            agent = soak.start()
            print(f"baseline: {n:.0f} s without load", flush=True)
            b0 = time.monotonic()
            soak.probe_until(b0 + n, during_load=False)
            b1 = time.monotonic()
            load_out = soak.start_load()
            l0 = time.monotonic() + 0.5  # the load's first query
            soak.probe_until(l0 + n, during_load=True)
            l1 = time.monotonic()
            assert soak.load is not None
            soak.load.wait(timeout=10 * QUERY_TIMEOUT_S + 10)
            report = json.loads(load_out.read_text(encoding="utf-8"))
            time.sleep(1.2)  # the status that closes the load phase
            soak.sampling.set()
            soak.figures(b0, b1, l0, l1, report)
            soak.close_clients()
            soak.result["agent_exit"] = agent.stop()
        finally:
            soak.close()
    return report_and_verdict(soak.result, args)


def _fmt(value: float | None, spec: str = ".1f") -> str:
    return "-" if value is None else format(value, spec)


def report_and_verdict(result: dict[str, Any], args: argparse.Namespace) -> int:
    base, load = result["baseline"], result["load"]
    q = load["queries"]
    rows: list[tuple[str, str, str]] = []
    for topic in sorted(set(base["recorded_per_s"]) | set(load["recorded_per_s"])):
        rows.append((f"recorded/s {topic}", _fmt(base["recorded_per_s"].get(topic), ".2f"),
                     _fmt(load["recorded_per_s"].get(topic), ".2f")))
    for name in sorted(load["driver_rate_hz"]):
        rows.append((f"driver rate_hz {name}", _fmt(base["driver_rate_hz"].get(name), ".2f"),
                     _fmt(load["driver_rate_hz"][name], ".2f")))
    rows += [
        ("dropped (recorder + queues)", f"{base['recorder_dropped'] + base['queue_dropped']}",
         f"{load['recorder_dropped'] + load['queue_dropped']}"),
        ("recorder p50 / p99 ms (<=)", f"{_fmt(base['recorder_p50_ms'], '.0f')} / "
         f"{_fmt(base['recorder_p99_ms'], '.0f')}",
         f"{_fmt(load['recorder_p50_ms'], '.0f')} / {_fmt(load['recorder_p99_ms'], '.0f')}"),
        ("probe status query p50 / p99 ms",
         f"{_fmt(base['probe']['p50'])} / {_fmt(base['probe']['p99'])}",
         f"{_fmt(load['probe']['p50'])} / {_fmt(load['probe']['p99'])}"),
        ("load queries p50 / p99 ms", "-",
         f"{_fmt(q['latency_ms']['p50'])} / {_fmt(q['latency_ms']['p99'])}"),
        ("load queries answered", "-",
         f"{q['answered']}/{q['queries']} ({q['answered_fraction']:.3f})"),
        ("bad triggers refused", "-",
         f"{q['by_kind'].get('bad trigger', {}).get('correct', 0)}/"
         f"{q['by_kind'].get('bad trigger', {}).get('sent', 0)}"),
        ("status puts per subscriber", "-",
         f"{q['status_per_subscriber']['min']}..{q['status_per_subscriber']['max']} "
         f"(bench saw {q['status_per_subscriber']['bench_saw']})"),
    ]
    for name in ("start", "end", "max"):
        rows.append((f"RSS {name} MiB", _fmt(base["rss_mib"][name]), _fmt(load["rss_mib"][name])))
    rows.append(("RSS slope MiB/min", _fmt(base["rss_mib"]["slope_per_min"], ".2f"),
                 _fmt(load["rss_mib"]["slope_per_min"], ".2f")))
    rows.append(("agent states", ",".join(base["states"]), ",".join(load["states"])))
    width = max(len(r[0]) for r in rows)
    print(f"\n{'':{width}}  {'baseline':>18}  {'load':>24}")
    for label, b, ld in rows:
        print(f"{label:{width}}  {b:>18}  {ld:>24}")
    for c in result.get("calibrations", []):
        print(f"calibration ({c['trigger']}) at {c['at_s']:.0f} s into the load: "
              f"{'accepted' if c['accepted'] else 'rejected: ' + '; '.join(c['reasons'] or [])}")

    failed = []
    dropped = load["recorder_dropped"] + load["queue_dropped"] + load["write_failures"]
    if dropped:
        failed.append(f"{dropped} messages dropped under load")
    for topic, rate in base["recorded_per_s"].items():
        got = load["recorded_per_s"].get(topic, 0.0)
        if topic.startswith("/selfcal") or topic == "/tf_static":
            continue  # events and transforms come as the agent's state changes
        if got < (1 - RATE_TOLERANCE) * rate:
            failed.append(f"{topic} recorded at {got:.2f}/s under load, {rate:.2f}/s without")
    p99 = load["recorder_p99_ms"]
    if p99 is None or p99 >= P99_LIMIT_MS:
        failed.append(f"recorder p99 {p99} ms under load")
    if q["answered"] < q["queries"] or q["correct"] < q["queries"]:
        failed.append(f"{q['answered']}/{q['queries']} queries answered, {q['correct']} "
                      f"correctly: {q['errors'][:3]}")
    saw = q["status_per_subscriber"]["bench_saw"]
    if q["status_per_subscriber"]["min"] < saw - 2:  # the phase edges differ by a second
        failed.append(f"a subscriber got {q['status_per_subscriber']['min']} status puts, "
                      f"the bench {saw}")
    slope = load["rss_mib"]["slope_per_min"]
    if not slope < args.rss_slope:
        failed.append(f"RSS grows {slope:.2f} MiB/min under load (limit {args.rss_slope})")
    if result.get("agent_exit") != 0:
        failed.append(f"the agent exited {result.get('agent_exit')} on SIGTERM")
    result["failed"] = failed
    out = ROOT / "bench" / "results"
    out.mkdir(exist_ok=True)
    (out / "zenoh_soak.json").write_text(json.dumps(result, indent=1, default=str))
    print("FAIL: " + "; ".join(failed) if failed else
          "PASS: nothing dropped, rates kept, p99 < 100 ms, every query answered, RSS flat")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
