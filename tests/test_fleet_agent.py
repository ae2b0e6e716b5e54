"""The fleet service with the real agent: a virtual robot, ``selfcal agent`` as a client of a
``selfcal router``, and ``selfcal fleet`` on the same router, each its own process."""

from __future__ import annotations

from agent import rig
from tests.fleet_harness import request, router, service, wait_for
from tests.zenoh_harness import client_config, get, open_session

ROBOT = "fleet-e2e"
TOKEN = "token-of-technician-bob"


def test_the_service_follows_the_real_agent_and_relays_a_technicians_requests(tmp_path):
    sim = rig.simulate_demo(tmp_path / "sim", name=ROBOT, seed=4)
    tokens = tmp_path / "tokens"
    tokens.write_text(f"bob {TOKEN}\n")
    children: list[rig.Child] = []
    try:
        with router() as endpoint:
            fake, info = rig.start_fake_robot(sim["log"], sim["robot"], tmp_path, start_in_s=3)
            children.append(fake)
            robot = rig.agent_robot_file(
                sim["robot"], tmp_path / "agent.toml", nav350_port=info["nav350_port"],
                can_port=info["can_port"], state_dir=tmp_path / "state", listen="tcp/x:1")
            text = robot.read_text().replace('listen = ["tcp/x:1"]',
                                             f'mode = "client"\nconnect = ["{endpoint}"]')
            robot.write_text(text)
            agent = rig.start_agent(robot, tmp_path / "state", tmp_path)
            children.append(agent)
            with service(endpoint, tmp_path / "fleet.sqlite", "--token-file", str(tokens)) as svc:
                seen = wait_for("the agent recording, seen by the service", lambda: (
                    (s := svc.maybe(f"/api/robots/{ROBOT}")) and s["alive"]
                    and (s["status"] or {}).get("state") == "recording" and s), timeout=90)
                assert seen["status"]["robot"] == ROBOT and seen["status"]["schema"] == 1
                client = open_session(client_config(endpoint))
                try:
                    # The stored status is the agent's, unchanged (its queryable's latest).
                    def same() -> bool:
                        [(ok, latest)] = get(client, f"selfcal/{ROBOT}/status")
                        return ok and svc.api(f"/api/robots/{ROBOT}")["status"] == latest
                    wait_for("the agent's status verbatim", same, timeout=30)
                finally:
                    client.close()
                url = svc.url + f"/api/robots/{ROBOT}/actions"
                status, body = request("POST", url, {"action": "cancel"}, token=TOKEN)
                assert status == 200 and body["reply"]["accepted"] is False
                assert body["reply"]["reason"] == "nothing to cancel"
                status, body = request("POST", url, {"action": "arm"}, token=TOKEN)
                assert status == 200 and body["reply"]["accepted"], body
                job = body["reply"]["job"]
                wait_for("armed", lambda: (s := svc.api(f"/api/robots/{ROBOT}")["status"])[
                    "armed"] and (s["progress"] or {}).get("job") == job, timeout=30)
                status, body = request("POST", url, {"action": "cancel"}, token=TOKEN)
                assert status == 200 and body["reply"]["accepted"], body
                log = svc.api("/api/actions")["actions"]
                assert [(a["who"], a["request"]["action"], a["reply"]["accepted"])
                        for a in reversed(log)] == [("bob", "cancel", False),
                                                    ("bob", "arm", True), ("bob", "cancel", True)]
                agent.kill()
                wait_for("offline", lambda: not svc.api(f"/api/robots/{ROBOT}")["alive"],
                         timeout=60)
                status, body = request("POST", url, {"action": "arm"}, token=TOKEN)
                assert status == 504 and "no answer" in body["error"], body
                # (the fleet-wide summary is shared for up to 1 s: wait for it to catch up)
                wait_for("offline alert", lambda: {(a["robot"], a["kind"]) for a in svc.api(
                    "/api/alerts")["alerts"]} == {(ROBOT, "offline"), (ROBOT, "stale")})
    finally:
        for child in reversed(children):
            child.kill()
