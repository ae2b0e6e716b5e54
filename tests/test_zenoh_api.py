"""The Zenoh interface across processes over loopback TCP, against the stub process."""

from __future__ import annotations

import json
import signal

import pytest

from agent.rig import free_port
from tests.zenoh_harness import (
    Collector,
    client_config,
    get,
    open_session,
    peer_config,
    stub,
    write_config,
)

R = "r1"


@pytest.fixture(scope="module")
def agent(tmp_path_factory):
    port = free_port()
    cfg = write_config(tmp_path_factory.mktemp("zenoh") / "robot.json5", peer_config(port))
    with stub(cfg, R, "--job-seconds", "0.4") as proc:
        yield port, proc


@pytest.fixture(scope="module")
def session(agent):
    s = open_session(client_config(f"tcp/127.0.0.1:{agent[0]}"))
    try:
        yield s
    finally:
        s.close()


@pytest.fixture
def watch(session):
    """Subscribe to status and calibration; undeclare afterwards."""
    status, calibration = Collector(), Collector()
    subs = [session.declare_subscriber(f"selfcal/{R}/status", status),
            session.declare_subscriber(f"selfcal/{R}/calibration", calibration)]
    try:
        yield status, calibration
    finally:
        for s in subs:
            s.undeclare()


def trigger(session, request) -> tuple[bool, dict]:
    payload = request if isinstance(request, bytes) else json.dumps(request).encode()
    replies = get(session, f"selfcal/{R}/trigger", payload)
    assert len(replies) == 1, replies
    return replies[0]


def body(item) -> dict:
    return json.loads(item[2])


def wait_idle(status: Collector, job: str) -> dict:
    item = status.wait(lambda i: (body(i).get("progress") or {}).get("job") == job
                       and body(i)["state"] == "idle")
    return body(item)


def test_late_joiner_gets_status_at_once(session):
    [(ok, status)] = get(session, f"selfcal/{R}/status")
    assert ok and status["schema"] == 1 and status["robot"] == R
    assert status["state"] == "idle" and "since" in status and "drivers" in status
    assert isinstance(status["calibration"], str)


def test_status_is_put_every_second(watch):
    status, _ = watch
    first = status.wait(lambda i: True, timeout=2.5)
    assert body(first)["schema"] == 1
    status.wait(lambda i: i is not first, timeout=2.5)


def test_current_calibration(session):
    [(ok, entry)] = get(session, f"selfcal/{R}/calibration")
    assert ok and entry["schema"] == 1 and entry["accepted"] is True
    assert set(entry["parameters"]) >= {"wheel_diameter", "laser_yaw"}


def test_history_limit_and_since(session):
    [(ok, all_)] = get(session, f"selfcal/{R}/calibration/history")
    assert ok and all_["schema"] == 1
    ids = [e["id"] for e in all_["entries"]]
    assert ids[-2:] == ["cal-1", "cal-0"]  # newest first
    [(ok, one)] = get(session, f"selfcal/{R}/calibration/history?limit=1")
    assert ok and [e["id"] for e in one["entries"]] == ids[:1]
    [(ok, recent)] = get(session, f"selfcal/{R}/calibration/history?since=2024-01-15T00:00:00Z")
    assert ok and "cal-0" not in [e["id"] for e in recent["entries"]]
    assert "cal-1" in [e["id"] for e in recent["entries"]]


@pytest.mark.parametrize("params, reason", [
    ("limit=0", "limit"), ("limit=ten", "limit"), ("limit=-1", "limit"),
    ("since=yesterday", "since"), ("colour=red", "unknown parameter"),
])
def test_history_bad_parameters(session, params, reason):
    [(ok, err)] = get(session, f"selfcal/{R}/calibration/history?{params}")
    assert not ok and reason in err["reason"] and err["schema"] == 1


def test_watch_windows_limit_and_bad_parameters(session):
    [(ok, all_)] = get(session, f"selfcal/{R}/watch")
    assert ok and all_["schema"] == 1 and all_["robot"] == R
    assert [w["id"] for w in all_["windows"]] == ["w-3", "w-2", "w-1"]  # newest first
    [(ok, one)] = get(session, f"selfcal/{R}/watch?limit=1")
    assert ok and [w["id"] for w in one["windows"]] == ["w-3"]
    for params, reason in (("limit=0", "limit"), ("limit=x", "limit"),
                           ("since=2024-01-01T00:00:00Z", "since"), ("colour=red", "unknown")):
        [(ok, err)] = get(session, f"selfcal/{R}/watch?{params}")
        assert not ok and reason in err["reason"], (params, err)


def test_calibrate_accepted_result_and_progress(session, watch):
    status, calibration = watch
    ok, reply = trigger(session, {"action": "calibrate", "seconds": 60})
    assert ok and reply["accepted"] is True and reply["job"]
    job = reply["job"]
    status.wait(lambda i: (body(i).get("progress") or {}).get("job") == job
                and body(i)["state"] == "calibrating")
    entry = body(calibration.wait(lambda i: body(i).get("job") == job))
    assert entry["accepted"] is True and entry["schema"] == 1 and entry["reasons"] == []
    assert wait_idle(status, job)["calibration"] == entry["id"]
    [(ok, current)] = get(session, f"selfcal/{R}/calibration")
    assert ok and current["id"] == entry["id"]


def test_calibrate_rejected_result(session, watch):
    _, calibration = watch
    ok, reply = trigger(session, {"action": "calibrate", "seconds": 10.5, "schema": 1})
    assert ok and reply["accepted"]
    entry = body(calibration.wait(lambda i: body(i).get("job") == reply["job"]))
    assert entry["accepted"] is False and "too short" in entry["reasons"][0]


def test_busy_then_cancel(session, watch):
    status, _ = watch
    ok, reply = trigger(session, {"action": "arm"})
    assert ok and reply["accepted"] and reply["reason"] == "armed"
    ok, busy = trigger(session, {"action": "calibrate", "seconds": 60})
    assert ok and busy["accepted"] is False and "busy" in busy["reason"] and busy["job"] is None
    ok, cancel = trigger(session, {"action": "cancel"})
    assert ok and cancel["accepted"] and cancel["job"] == reply["job"]
    assert wait_idle(status, reply["job"])["progress"]["phase"] == "cancelled"
    ok, again = trigger(session, {"action": "cancel"})
    assert ok and again["accepted"] is False and "nothing" in again["reason"]


def test_arm_then_result(session, watch):
    status, calibration = watch
    ok, reply = trigger(session, {"action": "arm"})
    assert ok and reply["accepted"]
    status.wait(lambda i: body(i)["state"] == "armed")
    entry = body(calibration.wait(lambda i: body(i).get("job") == reply["job"]))
    assert entry["accepted"] is True


def test_apply(session, watch):
    status, _ = watch
    ok, reply = trigger(session, {"action": "apply", "id": "cal-0"})
    assert ok and reply["accepted"], reply
    status.wait(lambda i: body(i)["calibration"] == "cal-0")
    ok, rejected = trigger(session, {"action": "apply", "id": "cal-1"})
    assert ok and not rejected["accepted"] and "rejected" in rejected["reason"]
    ok, unknown = trigger(session, {"action": "apply", "id": "cal-999"})
    assert ok and not unknown["accepted"] and "unknown" in unknown["reason"]


@pytest.mark.parametrize("payload, reason", [
    (b'{"action": "dance"}', "unknown action"),
    (b'{"action": "arm", "seconds": 5}', "unknown field 'seconds'"),
    (b'{"action": "calibrate", "seconds": 5, "colour": 1}', "unknown field 'colour'"),
    (b'{"action": "calibrate"}', "needs field 'seconds'"),
    (b'{"action": 3}', "action must be a string"),
    (b'{"action": "calibrate", "seconds": 0}', "seconds must be in"),
    (b'{"action": "calibrate", "seconds": -1}', "seconds must be in"),
    (b'{"action": "calibrate", "seconds": 1e9}', "seconds must be in"),
    (b'{"action": "calibrate", "seconds": NaN}', "not JSON"),
    (b'{"action": "calibrate", "seconds": "10"}', "seconds must be a number"),
    (b'{"action": "calibrate", "seconds": true}', "seconds must be a number"),
    (b'{"action": "apply", "id": ""}', "id must be"),
    (b'{"action": "apply", "id": 7}', "id must be"),
    (b"calibrate please", "not JSON"),
    (b'["arm"]', "JSON object"),
    (b"", "empty request"),
    (b'{"action": "arm", "pad": "' + b"x" * 2000 + b'"}', "too large"),
])
def test_trigger_refusals(session, payload, reason):
    ok, reply = trigger(session, payload)
    assert not ok and reply["accepted"] is False and reply["job"] is None
    assert reason in reply["reason"], reply
    [(ok, _)] = get(session, f"selfcal/{R}/status")  # still serving
    assert ok


def test_trigger_without_payload_and_wildcard(session):
    [(ok, reply)] = get(session, f"selfcal/{R}/trigger")
    assert not ok and "empty" in reply["reason"]
    [(ok, reply)] = get(session, "selfcal/*/trigger", json.dumps({"action": "arm"}).encode())
    assert not ok and "one robot" in reply["reason"]


def test_liveliness_vanishes_when_killed(tmp_path):
    port = free_port()
    cfg = write_config(tmp_path / "robot.json5", peer_config(port))
    with stub(cfg, "r-kill") as proc:
        watcher = open_session(client_config(f"tcp/127.0.0.1:{port}"))
        try:
            alive = Collector()
            sub = watcher.liveliness().declare_subscriber("selfcal/*/alive", alive, history=True)
            key = "selfcal/r-kill/alive"
            alive.wait(lambda i: i[0] == key and "PUT" in i[1])
            proc.send_signal(signal.SIGKILL)
            proc.wait(5)
            alive.wait(lambda i: i[0] == key and "DELETE" in i[1])
            sub.undeclare()
        finally:
            watcher.close()
