"""The shipped TLS + user/password + ACL examples, for real on tls/127.0.0.1 with throwaway certs.

Technicians trigger; the fleet reads status but its trigger gets no answer; without (or
with wrong) credentials nothing connects. The examples' paths and endpoints are swapped
for a temporary folder and a loopback port; everything else is used as shipped.
"""

from __future__ import annotations

import json
import subprocess

import pytest

from agent.acl import robot_acl
from agent.rig import free_port
from tests.zenoh_harness import ROOT, selfcal, stub

OPENSSL = "/usr/bin/openssl"
SYSTEMD = ROOT / "systemd"
ROBOT = "jarvis-01"
SHIPPED_LISTEN = "tls/192.168.10.21:7447"
SHIPPED_CONNECT = "tls/jarvis-01.fleet.example:7447"


def make_certs(folder) -> None:
    """A throwaway CA and a robot certificate for 127.0.0.1 / localhost."""
    def ssl(*args: str) -> None:
        subprocess.run([OPENSSL, *args], cwd=folder, check=True, capture_output=True, timeout=30)

    ec = ["-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes"]
    ssl("req", "-x509", *ec, "-keyout", "ca.key", "-out", "ca.pem", "-days", "1",
        "-subj", "/CN=selfcal-test-ca")
    ssl("req", *ec, "-keyout", "robot.key", "-out", "robot.csr", "-subj", f"/CN={ROBOT}")
    (folder / "ext.cnf").write_text("subjectAltName=IP:127.0.0.1,DNS:localhost\n"
                                    "basicConstraints=CA:FALSE\nextendedKeyUsage=serverAuth\n")
    ssl("x509", "-req", "-in", "robot.csr", "-CA", "ca.pem", "-CAkey", "ca.key",
        "-CAcreateserial", "-out", "robot.pem", "-days", "1", "-extfile", "ext.cnf")


def without_nulls(value):
    """zenoh's view of a config fills absent fields with null: drop them to compare."""
    if isinstance(value, dict):
        return {k: without_nulls(v) for k, v in value.items() if v is not None}
    if isinstance(value, list):
        return [without_nulls(v) for v in value]
    return value


def localise(name: str, folder, endpoint: str, **replace: str):
    text = (SYSTEMD / name).read_text()
    for old, new in {"/etc/selfcal/zenoh": str(folder), **replace}.items():
        assert old in text, f"{name} no longer holds {old!r}"
        text = text.replace(old, new)
    path = folder / name
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def secure(tmp_path_factory):
    folder = tmp_path_factory.mktemp("tls")
    make_certs(folder)
    (folder / "users.txt").write_text(
        "technician:change-me-technician\nfleet:change-me-fleet\n")
    endpoint = f"tls/127.0.0.1:{free_port()}"
    robot = localise("zenoh-robot.json5", folder, endpoint, **{SHIPPED_LISTEN: endpoint})
    files = {who: localise(f"zenoh-{who}.json5", folder, endpoint, **{SHIPPED_CONNECT: endpoint})
             for who in ("technician", "fleet-client")}
    nobody = folder / "nobody.json5"
    nobody.write_text(files["fleet-client"].read_text().replace(
        'auth: { usrpwd: { user: "fleet", password: "change-me-fleet" } },', ""))
    wrong = folder / "wrong.json5"
    wrong.write_text(files["technician"].read_text().replace(
        "change-me-technician", "guess"))
    files.update(nobody=nobody, wrong=wrong, endpoint=endpoint)
    assert "usrpwd" not in nobody.read_text() and "guess" in wrong.read_text()
    with stub(robot, ROBOT, "--job-seconds", "0.2", timeout=15):
        yield files


def test_shipped_acl_is_the_generators():
    import zenoh

    shipped = zenoh.Config.from_file(str(SYSTEMD / "zenoh-robot.json5"))
    acl = json.loads(shipped.get_json("access_control"))
    want = robot_acl(ROBOT, technicians=["technician"], fleet=["fleet"])
    assert {k: without_nulls(acl[k]) for k in want} == want
    assert json.loads(shipped.get_json("scouting/multicast/enabled")) is False


def test_technician_triggers(secure):
    done = selfcal("trigger", ROBOT, "--calibrate", "60", "--wait", "--wait-timeout", "10",
                   "--timeout", "3", config=secure["technician"])
    assert done.returncode == 0, done.stdout + done.stderr
    assert "result: cal-" in done.stdout and "accepted" in done.stdout


def test_fleet_reads_but_cannot_trigger(secure):
    done = selfcal("watch", "--once", "--timeout", "3", config=secure["fleet-client"])
    assert done.returncode == 0, done.stderr
    assert f"{ROBOT}  yes" in done.stdout
    done = selfcal("trigger", ROBOT, "--arm", "--timeout", "2", config=secure["fleet-client"])
    assert done.returncode == 4
    assert "no answer: robot not reachable or not authorised" in done.stderr


def test_fleet_queries_watch_and_may_subscribe_to_drift(secure):
    import zenoh

    session = zenoh.open(zenoh.Config.from_file(str(secure["fleet-client"])))
    try:
        sub = session.declare_subscriber(f"selfcal/{ROBOT}/drift", lambda s: None)
        replies = list(session.get(f"selfcal/{ROBOT}/watch?limit=5", timeout=5.0))
        assert replies and replies[0].ok is not None, replies
        body = json.loads(bytes(replies[0].ok.payload.to_bytes()))
        assert [w["id"] for w in body["windows"]] == ["w-3", "w-2", "w-1"]
        sub.undeclare()
    finally:
        session.close()


@pytest.mark.parametrize("who", ["nobody", "wrong"])
def test_no_or_wrong_credentials_cannot_connect(secure, who):
    done = selfcal("trigger", ROBOT, "--cancel", "--timeout", "2", config=secure[who])
    assert done.returncode == 4 and "not authorised" in done.stderr


def test_plain_tcp_is_refused(secure):
    plain = secure["endpoint"].replace("tls/", "tcp/")
    done = selfcal("trigger", ROBOT, "--cancel", "--timeout", "2", "--connect", plain,
                   config=secure["technician"])
    assert done.returncode == 4 and "not authorised" in done.stderr
