"""The fleet service's systemd unit and its zenoh example: directives, `systemd-analyze`,
and the web stack under MemoryDenyWriteExecute's seccomp filter."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

from tests.test_systemd_unit import (
    MAX_EXPOSURE,
    MDWE_CHILD,
    ROOT,
    need_tool,
    parse_unit,
    run_under_mdwe,
    runnable_copy,
    values,
)

UNIT = ROOT / "systemd" / "selfcal-fleet.service"
AGENT_UNIT = ROOT / "systemd" / "selfcal-agent.service"
HARDENING = ("ProtectSystem", "ProtectHome", "PrivateTmp", "PrivateDevices", "NoNewPrivileges",
             "CapabilityBoundingSet", "RestrictNamespaces", "LockPersonality",
             "MemoryDenyWriteExecute", "SystemCallArchitectures", "RestrictRealtime",
             "ProtectKernelTunables", "ProtectKernelModules", "ProtectControlGroups")


@pytest.fixture(scope="module")
def service() -> list[tuple[str, str]]:
    return parse_unit(UNIT.read_text())["Service"]


def test_it_runs_the_fleet_command_on_loopback_http(service) -> None:
    [cmd] = values(service, "ExecStart")
    assert cmd.startswith("/opt/selfcal/venv/bin/selfcal fleet ")
    assert "--http 127.0.0.1:" in cmd and "--db /var/lib/selfcal-fleet/" in cmd
    assert values(service, "StateDirectory") == ["selfcal-fleet"]
    assert "PYTHONUNBUFFERED=1" in values(service, "Environment")
    assert values(service, "Restart") == ["on-failure"]


def test_hardening_matches_the_agents(service) -> None:
    agent = parse_unit(AGENT_UNIT.read_text())["Service"]
    for key in HARDENING:
        assert values(service, key) == values(agent, key), key
    assert "AF_CAN" not in values(service, "RestrictAddressFamilies")[0]


def test_the_zenoh_example_is_the_fleet_account_as_a_client() -> None:
    import zenoh

    path = ROOT / "systemd" / "zenoh-fleet-service.json5"
    zenoh.Config.from_file(str(path))
    text = path.read_text()
    assert re.search(r'mode:\s*"client"', text) and 'user: "fleet"' in text
    assert "--zenoh-config /etc/selfcal/zenoh/fleet-service.json5" in UNIT.read_text()


def test_systemd_analyze_verify_and_exposure(tmp_path: Path) -> None:
    tool = need_tool("systemd-analyze")
    unit = runnable_copy(tmp_path, UNIT)
    proc = subprocess.run([tool, "verify", str(unit)], capture_output=True, text=True,
                          timeout=120)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0 and unit.name not in out, out
    proc = subprocess.run([tool, "security", "--offline=true", "--no-pager", str(unit)],
                          capture_output=True, text=True, timeout=120)
    out = proc.stdout + proc.stderr
    match = re.search(r"Overall exposure level for \S+: (\d+\.\d+)", out)
    assert match and float(match.group(1)) <= MAX_EXPOSURE, out


FLEET_CHILD = MDWE_CHILD.split("\nimport numpy")[0] + """
import json, zenoh
from starlette.testclient import TestClient
from fleet.ingest import decode
from fleet.store import Store
from fleet.views import Settings
from fleet.web.app import create_app
store = Store(sys.argv[2])
body = {"schema": 1, "robot": "r1", "id": "cal-0", "accepted": True,
        "created": "2026-01-01T00:00:00+00:00", "parameters": {"laser_yaw": 0.001}}
store.write([decode("calibration", "r1", json.dumps(body).encode())])
client = TestClient(create_app(store, Settings()))
assert client.get("/").status_code == 200
assert client.get("/robots/r1").status_code == 200
assert client.get("/api/robots/r1/calibrations").json()["entries"] == [body]
conf = zenoh.Config()
conf.insert_json5("scouting/multicast/enabled", "false")
zenoh.open(conf).close()
print("ok")
"""


def test_the_web_stack_works_under_memory_deny_write_execute(tmp_path: Path) -> None:
    proc = run_under_mdwe(FLEET_CHILD, str(tmp_path / "fleet.sqlite"))
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stdout + proc.stderr
