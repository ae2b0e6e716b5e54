"""The fleet service end to end: a router, the robot (the agent's interface stub), the service
and clients, each its own process over loopback TCP."""

from __future__ import annotations

import json
import signal
import time

from agent.rig import free_port
from tests.fleet_harness import request, router, service, wait_for
from tests.pg_harness import postgres
from tests.zenoh_harness import (
    client_config,
    get,
    open_session,
    stub,
    write_config,
)

R = "r1"
DRIFT = {"schema": 1, "robot": R, "drifted": ["laser_yaw"], "z": {"laser_yaw": 75.2},
         "estimate": {"laser_yaw": 0.0274}, "in_force": "cal-0",
         "since": "2026-12-17T10:00:00.000+00:00", "watch": ["w-0007", "w-0008"],
         "mode": "propose", "applied": None}


def _bare(entry: dict) -> dict:
    """An entry without the envelope ``publish_calibration`` adds to a live put."""
    return {k: v for k, v in entry.items() if k not in ("schema", "robot")}


def agent_history(session) -> list[dict]:
    [(ok, body)] = get(session, f"selfcal/{R}/calibration/history?limit=100")
    assert ok, body
    return body["entries"]


def test_the_api_returns_the_agents_entries_and_bad_payloads_are_counted(tmp_path):
    with router() as endpoint:
        robot_cfg = write_config(tmp_path / "robot.json5", client_config(endpoint))
        with stub(robot_cfg, R), service(endpoint, tmp_path / "fleet.sqlite") as svc:
            client = open_session(client_config(endpoint))
            try:
                history = agent_history(client)
                got = wait_for("backfilled history",
                               lambda: (e := svc.entries(R)) and len(e) == len(history) and e)
                assert got == history  # unchanged, newest first
                robot = wait_for("status",
                                 lambda: (r := svc.api(f"/api/robots/{R}"))["status"] and r)
                assert robot["alive"] and robot["status"]["robot"] == R
                assert robot["in_force"] == next(e for e in history if e["id"] == "cal-0")
                assert {a["kind"] for a in robot["alerts"]} == {"rejected", "stale"}

                # Junk on every key, a robot whose history answers junk, then a real drift.
                for kind in ("status", "calibration", "drift"):
                    client.put(f"selfcal/{R}/{kind}", b"{not json")
                    client.put(f"selfcal/{R}/{kind}", b"[1, 2, 3]")
                junk = client.declare_queryable(
                    "selfcal/junk/calibration/history",
                    lambda q: q.reply("selfcal/junk/calibration/history", b"\x00garbage"))
                token = client.liveliness().declare_token("selfcal/junk/alive")
                client.put(f"selfcal/{R}/drift", json.dumps(DRIFT).encode())
                stats = wait_for("bad payloads counted", lambda: (s := svc.api("/api/stats"))
                                 ["ingest"]["bad"].get("history") and s)
                assert stats["ingest"]["bad"] == {"status": 2, "calibration": 2, "drift": 2,
                                                  "history": 1}
                drift = wait_for("drift", lambda: svc.api(f"/api/robots/{R}")["drift"])
                assert drift == DRIFT
                wait_for("drift alert", lambda: {
                    "robot": R, "kind": "drift", "message": "drift confirmed: laser_yaw",
                    "since": DRIFT["since"]} in svc.api("/api/alerts")["alerts"])
                assert svc.proc.poll() is None
                status_after = svc.api(f"/api/robots/{R}")["status"]["time"]
                wait_for("status still flowing",
                         lambda: svc.api(f"/api/robots/{R}")["status"]["time"] > status_after)
                # Read-only without --token-file; the CSV and a bad limit.
                status, body = request("POST", svc.url + f"/api/robots/{R}/actions",
                                       {"action": "arm"}, token="x" * 20)
                assert status == 403 and "read-only" in body["error"]
                status, csv = request("GET", svc.url + f"/api/robots/{R}/calibrations.csv")
                assert status == 200 and csv.splitlines()[1].startswith("cal-1,")
                status, body = request("GET", svc.url + f"/api/robots/{R}/calibrations?limit=x")
                assert status == 400 and "limit" in body["error"]
                assert request("GET", svc.url + "/api/robots/nobody")[0] == 404
                status, body = request("GET", svc.url + f"/api/robots/{R}?history=-1")
                assert status == 400 and "history must be" in body["error"]
                assert svc.api(f"/api/robots/{R}?history=0")["status_history"] == []
                assert len(svc.api(f"/api/robots/{R}?history=1")["status_history"]) == 1
                token.undeclare()
                junk.undeclare()
                # A robot's drift-watch windows, asked live and passed on unchanged (robot
                # "w1" played by this session, so that only its queryable answers).
                client.put("selfcal/w1/status", json.dumps(
                    {"schema": 1, "robot": "w1", "state": "recording"}).encode())
                wait_for("w1 known", lambda: svc.maybe("/api/robots/w1"))
                windows = [{"id": f"w-{i}", "verdict": "consistent", "z": {"laser_yaw": 0.1 * i},
                            "created": f"2026-12-17T10:0{i}:00+00:00"} for i in range(3)]
                answer = client.declare_queryable("selfcal/w1/watch", lambda q: q.reply(
                    "selfcal/w1/watch", json.dumps({"windows": windows, "schema": 1,
                                                     "robot": "w1"}).encode()))
                # Until the queryable's declaration has reached the service (a busy machine
                # takes longer) the service answers 504, no answer: ask until it is there.
                got = wait_for("w1's watch answered", lambda: svc.maybe(
                    "/api/robots/w1/watch?limit=3"), timeout=60.0)
                assert got == {"robot": "w1", "windows": windows}
                answer.undeclare()
                refuse = client.declare_queryable("selfcal/w1/watch", lambda q: q.reply_err(
                    json.dumps({"reason": "no drift watch on this robot"}).encode()))
                got = wait_for("w1's watch refused", lambda: (
                    b := svc.maybe("/api/robots/w1/watch")) and "reason" in b and b,
                    timeout=60.0)
                assert got == {
                    "robot": "w1", "windows": [], "reason": "no drift watch on this robot"}
                refuse.undeclare()
                assert request("GET", svc.url + "/api/robots/nobody/watch")[0] == 404
            finally:
                client.close()


def test_a_restarted_service_backfills_and_a_killed_robot_shows_offline(tmp_path):
    db = tmp_path / "fleet.sqlite"
    with router() as endpoint:
        robot_cfg = write_config(tmp_path / "robot.json5", client_config(endpoint))
        with stub(robot_cfg, R, "--job-seconds", "0.2") as robot:
            client = open_session(client_config(endpoint))
            try:
                with service(endpoint, db) as svc:
                    wait_for("backfill", lambda: len(svc.entries(R)) == 2)
                assert svc.proc.returncode == 0  # SIGTERM: queued events written, then exit 0
                # While the service is down, the robot calibrates.
                [(ok, reply)] = get(client, f"selfcal/{R}/trigger", json.dumps(
                    {"schema": 1, "action": "calibrate", "seconds": 60}).encode())
                assert ok and reply["accepted"], reply
                made = wait_for("calibration made", lambda: next(
                    (e for e in agent_history(client) if e.get("job") == reply["job"]), None))
                with service(endpoint, db) as svc:
                    entries = wait_for("backfilled after restart",
                                       lambda: (e := svc.entries(R)) and len(e) == 3 and e)
                    assert entries[0] == made
                    assert [e["id"] for e in entries] == [made["id"], "cal-1", "cal-0"]
                    # Killed: its session drops, the router withdraws its liveliness token.
                    assert svc.api(f"/api/robots/{R}")["alive"]
                    robot.send_signal(signal.SIGKILL)
                    robot.wait(10)
                    wait_for("offline", lambda: not svc.api(f"/api/robots/{R}")["alive"],
                             timeout=60)
                    wait_for("offline alert", lambda: "offline" in [
                        a["kind"] for a in svc.api("/api/alerts")["alerts"]])
            finally:
                client.close()


def test_technician_actions_need_a_matching_token_and_are_logged(tmp_path):
    tokens = tmp_path / "tokens"
    tokens.write_text("# technicians\nalice s3cret-token-of-alice\n")
    with router() as endpoint:
        robot_cfg = write_config(tmp_path / "robot.json5", client_config(endpoint))
        with stub(robot_cfg, R, "--job-seconds", "0.2"), service(
                endpoint, tmp_path / "fleet.sqlite", "--token-file", str(tokens)) as svc:
            wait_for("robot seen", lambda: svc.entries(R))
            url = svc.url + f"/api/robots/{R}/actions"
            assert request("POST", url, {"action": "arm"})[0] == 401
            assert request("POST", url, {"action": "arm"}, token="wrong-token-xxxxxxx")[0] == 401
            status, body = request("POST", url, {"action": "calibrate"},
                                   token="s3cret-token-of-alice")
            assert status == 400 and "seconds" in body["error"]
            status, body = request("POST", url, {"action": "calibrate", "seconds": 60},
                                   token="s3cret-token-of-alice")
            assert status == 200 and body["who"] == "alice" and body["reply"]["accepted"]
            job = body["reply"]["job"]
            entry = wait_for("result of the technician's job", lambda: next(
                (e for e in svc.entries(R) if e.get("job") == job), None))
            assert entry["accepted"]
            [logged, *_] = svc.api("/api/actions")["actions"]
            assert logged["who"] == "alice" and logged["robot"] == R
            assert logged["request"] == {"schema": 1, "action": "calibrate", "seconds": 60.0}
            for ghost in ("ghost", "*", "r$*"):  # only a robot heard of, never a pattern
                status, body = request("POST", svc.url + f"/api/robots/{ghost}/actions",
                                       {"action": "arm"}, token="s3cret-token-of-alice")
                assert status == 404 and "unknown robot" in body["error"], ghost


def test_two_services_share_one_postgresql_database(tmp_path):
    with postgres() as db, router() as endpoint:
        robot_cfg = write_config(tmp_path / "robot.json5", client_config(endpoint))
        with stub(robot_cfg, R, "--job-seconds", "0.2"), \
                service(endpoint, db, log_dir=tmp_path) as one, \
                service(endpoint, db, log_dir=tmp_path) as two:
            client = open_session(client_config(endpoint))
            try:
                [(ok, reply)] = get(client, f"selfcal/{R}/trigger", json.dumps(
                    {"schema": 1, "action": "calibrate", "seconds": 45}).encode())
                assert ok and reply["accepted"], reply
                wait_for("the new entry", lambda: any(
                    e.get("job") == reply["job"] for e in one.entries(R)))
                history = agent_history(client)
            finally:
                client.close()
            assert len(history) == 3
            for svc in (one, two):  # both heard everything; the database holds it once
                # The new entry as put live (with "schema" and "robot"), the others from history
                wait_for("all entries", lambda s=svc: [_bare(e) for e in s.entries(R)] == history)
                assert svc.api("/api/stats")["rows"]["calibrations"] == 3
                assert svc.api("/api/stats")["rows"]["robots"] == 1


def test_the_service_as_a_listening_peer(tmp_path):
    port = free_port()
    robot_cfg = write_config(tmp_path / "robot.json5",
                             client_config(f"tcp/127.0.0.1:{port}", timeout_ms=20000))
    with service(None, tmp_path / "fleet.sqlite", "--listen", f"tcp/127.0.0.1:{port}") as svc, \
            stub(robot_cfg, R, timeout=30):
        robot = wait_for("robot seen", lambda: (r := svc.maybe(f"/api/robots/{R}")) and
                         r["alive"] and r["status"] and r)
        assert robot["status"]["robot"] == R and len(svc.entries(R)) == 2


def test_a_second_site_joins_through_its_router(tmp_path):
    """Robots of site B on B's router, B's router connected to A's, the service on A's."""
    with router() as site_a, router("--connect", site_a) as site_b:
        robot_cfg = write_config(tmp_path / "robot.json5", client_config(site_b))
        with service(site_a, tmp_path / "fleet.sqlite") as svc, stub(robot_cfg, "b-01") as robot:
            seen = wait_for("site B's robot", lambda: (r := svc.maybe("/api/robots/b-01"))
                            and r["alive"] and r["status"] and len(svc.entries("b-01")) == 2
                            and r, timeout=60)
            assert seen["status"]["robot"] == "b-01"
            robot.terminate()
            robot.wait(15)
            wait_for("offline", lambda: not svc.api("/api/robots/b-01")["alive"], timeout=60)


def test_a_history_query_that_gets_no_answer_is_asked_again(tmp_path):
    """A robot alive before its history queryable answers is backfilled by a later try."""
    entry = {"id": "late-1", "accepted": True, "created": "2026-12-17T08:00:00+00:00",
             "parameters": {"laser_yaw": 0.001}}
    with router() as endpoint, service(endpoint, tmp_path / "fleet.sqlite") as svc:
        client = open_session(client_config(endpoint))
        try:
            token = client.liveliness().declare_token("selfcal/late/alive")
            wait_for("alive", lambda: (r := svc.maybe("/api/robots/late")) and r["alive"])
            time.sleep(2.0)  # the first tries find nobody answering
            history = client.declare_queryable(
                "selfcal/late/calibration/history",
                lambda q: q.reply("selfcal/late/calibration/history",
                                  json.dumps({"entries": [entry]}).encode()))
            assert wait_for("backfilled by a retry", lambda: svc.entries("late")) == [entry]
            assert svc.api("/api/stats")["ingest"]["backfill"]["retried"] >= 1
            history.undeclare()
            token.undeclare()
        finally:
            client.close()
