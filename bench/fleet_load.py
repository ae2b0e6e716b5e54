"""Load generator for bench/bench_fleet.py: N robots on Zenoh in the agent's exact schema.

``python -m bench.fleet_load --connect ENDPOINT --robots N --seconds S --out FILE``

Robots are spread over ``--sessions`` client sessions of one router. Each robot: a
liveliness token, a status put at 1 Hz (the agent's status, with a ``watch`` object), a
history queryable (``selfcal/R/calibration/history``: its entries, newest first), now and
then a calibration put (one in five rejected) or a drift event. Robots come and go: every
5 s ``--churn`` of them withdraw their token and stop publishing; while away they still
calibrate (entries only in their history, as an agent cut off from the network does), and
on return they must be backfilled by the service. At the end FILE gets every calibration id
made and every drift published, for the loss count.
"""

from __future__ import annotations

import argparse
import json
import random
import sys
import threading
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import zenoh

from agent.api import encode

PARAMS = {"wheel_diameter": 0.1522, "wheelbase": 0.5891, "steering_offset": -0.98995,
          "laser_x": 0.194, "laser_y": 0.0, "laser_yaw": 0.0012}
SIGMA = {"wheel_diameter": 2e-5, "wheelbase": 1e-4, "steering_offset": 1e-4, "laser_x": 3e-4,
         "laser_y": 3e-4, "laser_yaw": 2e-4}


def now() -> str:
    return datetime.now(UTC).isoformat(timespec="milliseconds")


class Robot:
    def __init__(self, rid: str, session: Any, rng: random.Random) -> None:
        self.rid, self.session, self.rng = rid, session, rng
        self.lock = threading.Lock()
        self.n = 0
        self.history: list[dict[str, Any]] = []  # newest first
        self.in_force: str | None = None
        self.token: Any = None
        self.since = now()
        for _ in range(2):
            self.calibrate(publish=False)

    def calibrate(self, publish: bool) -> dict[str, Any]:
        accepted = self.rng.random() >= 0.2
        with self.lock:
            self.n += 1
            entry = {"id": f"{self.rid}-cal-{self.n}", "job": f"job-{self.n}",
                     "accepted": accepted, "trigger": "manoeuvre",
                     "reasons": [] if accepted else ["laser_yaw sigma above limit"],
                     "parameters": {k: v * (1 + self.rng.gauss(0, 1e-4))
                                    for k, v in PARAMS.items()},
                     "uncertainty": dict(SIGMA), "created": now()}
            self.history.insert(0, entry)
            if accepted:
                self.in_force = entry["id"]
        if publish:
            self.session.put(f"selfcal/{self.rid}/calibration",
                             encode({**entry, "schema": 1, "robot": self.rid}))
        return entry

    def status(self) -> None:
        body = {"time": now(), "state": "idle", "since": self.since,
                "drivers": {"nav350": {"rate_hz": 8.0, "faults": 0},
                            "can": {"rate_hz": 25.0, "faults": 0}},
                "progress": None, "calibration": self.in_force,
                "log": "/var/lib/selfcal/logs/segment-0001.mcap", "disk_free": 12_000_000_000,
                "last_error": None, "watch": {"verdict": "consistent", "time": now(),
                                              "z": {"laser_yaw": self.rng.gauss(0, 1)},
                                              "drift": None},
                "schema": 1, "robot": self.rid}
        self.session.put(f"selfcal/{self.rid}/status", encode(body))

    def drift(self) -> dict[str, Any]:
        body = {"schema": 1, "robot": self.rid, "drifted": ["laser_yaw"],
                "z": {"laser_yaw": 7.5}, "estimate": {"laser_yaw": 0.028},
                "in_force": self.in_force, "since": now(),
                "watch": [f"w-{self.n}-a", f"w-{self.n}-b"], "mode": "propose", "applied": None}
        self.session.put(f"selfcal/{self.rid}/drift", encode(body))
        return body

    def appear(self) -> None:
        self.token = self.session.liveliness().declare_token(f"selfcal/{self.rid}/alive")

    def leave(self) -> None:
        self.token.undeclare()
        self.token = None


def answer_history(robots: dict[str, Robot]):
    def on_query(query: Any) -> None:
        parts = str(query.key_expr).split("/")
        robot = robots.get(parts[1]) if len(parts) == 4 else None
        if robot is None or robot.token is None:
            return
        limit = int(dict(query.parameters).get("limit", "100"))
        with robot.lock:
            entries = robot.history[:limit]
        query.reply(str(query.key_expr), encode({"entries": entries, "schema": 1,
                                                 "robot": robot.rid}))
    return on_query


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--connect", required=True)
    p.add_argument("--robots", type=int, default=100)
    p.add_argument("--seconds", type=float, default=60.0)
    p.add_argument("--sessions", type=int, default=4)
    p.add_argument("--calibrations-per-s", type=float, default=None,
                   help="fleet-wide (default robots / 50)")
    p.add_argument("--drift-per-s", type=float, default=None, help="default robots / 200")
    p.add_argument("--churn", type=float, default=0.02, help="share of robots toggled per 5 s")
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args()
    rng = random.Random(1)
    cfg = {"mode": "client", "connect": {"endpoints": [args.connect], "timeout_ms": 10000},
           "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}}}
    sessions = [zenoh.open(zenoh.Config.from_json5(json.dumps(cfg)))
                for _ in range(min(args.sessions, args.robots))]
    robots: dict[str, Robot] = {}
    queryables = []
    for k, session in enumerate(sessions):
        mine = {f"bot-{i:04d}": Robot(f"bot-{i:04d}", session, rng)
                for i in range(k, args.robots, len(sessions))}
        robots.update(mine)
        queryables.append(session.declare_queryable("selfcal/*/calibration/history",
                                                    answer_history(mine)))
    for robot in robots.values():
        robot.appear()
    print("ready", flush=True)
    cal_rate = args.calibrations_per_s or args.robots / 50
    drift_rate = args.drift_per_s or args.robots / 200
    order = list(robots.values())
    published_cal = published_drift = status_puts = 0
    drifts: list[list[str]] = []
    start = time.monotonic()
    tick, ticks_per_s, next_churn = 0, 10, start + 5
    cal_due = drift_due = 0.0
    while (elapsed := time.monotonic() - start) < args.seconds:
        slice_ = order[tick % ticks_per_s::ticks_per_s]
        for robot in slice_:
            if robot.token is not None:
                robot.status()
                status_puts += 1
        cal_due += cal_rate / ticks_per_s
        drift_due += drift_rate / ticks_per_s
        while cal_due >= 1:
            cal_due -= 1
            robot = rng.choice(order)
            robot.calibrate(publish=robot.token is not None)
            published_cal += robot.token is not None
        while drift_due >= 1:
            drift_due -= 1
            robot = rng.choice(order)
            if robot.token is not None:
                body = robot.drift()
                drifts.append([robot.rid, f"{body['since']}|{','.join(body['watch'])}"])
                published_drift += 1
        if time.monotonic() >= next_churn:
            next_churn += 5
            for robot in rng.sample(order, max(1, int(args.churn * len(order)))):
                robot.appear() if robot.token is None else robot.leave()
        tick += 1
        time.sleep(max(0.0, start + tick / ticks_per_s - time.monotonic()))
    for robot in robots.values():  # everyone back, so the service can backfill the absent
        if robot.token is None:
            robot.appear()
    made = [[r.rid, e["id"]] for r in robots.values() for e in r.history]
    args.out.write_text(json.dumps({
        "robots": args.robots, "seconds": elapsed, "status_puts": status_puts,
        "calibrations_published": published_cal, "calibrations_made": made,
        "drifts": drifts}))
    print("done", flush=True)
    sys.stdin.readline()  # stay up (queryables answering) until the bench says stop
    for q in queryables:
        q.undeclare()
    for robot in robots.values():
        if robot.token is not None:
            robot.leave()
    for session in sessions:
        session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
