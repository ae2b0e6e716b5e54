"""Pure validators: trigger payloads, history parameters, the [zenoh] table, the ACL."""

from __future__ import annotations

import json
import math
from datetime import UTC, datetime

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agent.acl import robot_acl
from agent.requests import (
    TriggerRefused,
    TriggerRequest,
    parse_history_parameters,
    parse_trigger,
)
from agent.zenoh_config import DEFAULT_ENDPOINT, validate_zenoh_table


@pytest.mark.parametrize("payload, expected", [
    (b'{"action": "calibrate", "seconds": 90}', TriggerRequest("calibrate", seconds=90.0)),
    (b'{"action": "calibrate", "seconds": 3600}', TriggerRequest("calibrate", seconds=3600.0)),
    (b'{"action": "arm", "schema": 1}', TriggerRequest("arm")),
    (b'{"action": "cancel"}', TriggerRequest("cancel")),
    (b'{"action": "apply", "id": "cal-7"}', TriggerRequest("apply", id="cal-7")),
])
def test_valid(payload, expected):
    assert parse_trigger(payload) == expected
    assert parse_trigger(expected.encode()) == expected


@pytest.mark.parametrize("payload, reason", [
    (None, "empty"), (b"", "empty"), (b"\xff\xfe", "UTF-8"), (b"{", "not JSON"),
    (b"[]", "JSON object"), (b"3", "JSON object"), (b'"arm"', "JSON object"),
    (b"{}", "missing field 'action'"), (b'{"action": null}', "string"),
    (b'{"action": "ARM"}', "unknown action"), (b'{"action": "arm", "id": "x"}', "unknown field"),
    (b'{"action": "cancel", "seconds": 1}', "unknown field"),
    (b'{"action": "apply"}', "needs field 'id'"), (b'{"action": "apply", "id": " x"}', "id"),
    (b'{"action": "apply", "id": "a\\nb"}', "id"), (b'{"action": "apply", "id": null}', "id"),
    (b'{"action": "calibrate", "seconds": Infinity}', "not JSON"),
    (b'{"action": "calibrate", "seconds": 1e999}', "seconds must be in"),
    (b'{"action": "calibrate", "seconds": ' + b"9" * 400 + b"}", "seconds must be in"),
    (b'{"action": "calibrate", "seconds": 3600.001}', "seconds must be in"),
    (b'{"action": "calibrate", "seconds": [1]}', "number"),
    (b'{"action": "arm", "action": "cancel"}', "twice"),
    (b'{"action": "arm", "schema": 2}', "schema"), (b'{"action": "arm", "schema": true}', "schema"),
])
def test_refused(payload, reason):
    with pytest.raises(TriggerRefused) as info:
        parse_trigger(payload)
    assert reason in info.value.reason


def test_max_seconds_is_the_daemons():
    assert parse_trigger(b'{"action": "calibrate", "seconds": 500}', max_seconds=600).seconds == 500
    with pytest.raises(TriggerRefused, match=r"\(0, 600\]"):
        parse_trigger(b'{"action": "calibrate", "seconds": 601}', max_seconds=600)
    with pytest.raises(TriggerRefused, match="too large"):
        parse_trigger(b'{"action": "arm"}', max_bytes=10)


@settings(max_examples=300, deadline=None)
@given(st.one_of(st.binary(max_size=200), st.recursive(
    st.none() | st.booleans() | st.floats() | st.integers() | st.text(max_size=10),
    lambda c: st.lists(c, max_size=3) | st.dictionaries(
        st.sampled_from(["action", "seconds", "id", "schema", "x"]), c, max_size=4),
    max_leaves=8).map(lambda v: json.dumps(v).encode())))
def test_fuzz_only_valid_requests_or_refusals(payload):
    try:
        req = parse_trigger(payload)
    except TriggerRefused as exc:
        assert exc.reason
        return
    assert req.action in ("calibrate", "arm", "cancel", "apply")
    if req.action == "calibrate":
        assert math.isfinite(req.seconds) and 0 < req.seconds <= 3600
    if req.action == "apply":
        assert isinstance(req.id, str) and req.id


def test_history_parameters():
    assert parse_history_parameters({}) == (None, None)
    limit, since = parse_history_parameters({"limit": "5", "since": "2024-03-01T12:00:00",
                                             "_time": "ignored"})
    assert limit == 5 and since == datetime(2024, 3, 1, 12, tzinfo=UTC)
    for bad in ({"limit": "0"}, {"limit": "1001"}, {"limit": "²"}, {"since": "soon"},
                {"order": "asc"}):
        with pytest.raises(ValueError):
            parse_history_parameters(bad)


def test_zenoh_table_defaults_and_errors():
    assert validate_zenoh_table(None)["listen"] == [DEFAULT_ENDPOINT]
    assert validate_zenoh_table({"mode": "client", "connect": ["tcp/10.0.0.1:7447"]})[
        "listen"] == []
    assert str(validate_zenoh_table({"config": "z.json5"})["config"]) == "z.json5"
    for table, key in [
        ({"listen": "tcp/127.0.0.1:7447"}, "[zenoh] listen must be a list of endpoints"),
        ({"connect": [7447]}, "[zenoh] connect"), ({"mode": "router2"}, "[zenoh] mode"),
        ({"mode": "client"}, "[zenoh] connect"), ({"colour": 1}, "[zenoh] colour"),
        ({"mode": "client", "connect": ["tcp/a:1"], "listen": ["tcp/b:1"]}, "[zenoh] listen"),
        ({"config": "z.json5", "listen": []}, "[zenoh] listen"), ({"config": ""}, "[zenoh] config"),
        ({"multicast_scouting": "no"}, "[zenoh] multicast_scouting"),
    ]:
        with pytest.raises(ValueError) as info:
            validate_zenoh_table(table)
        assert str(info.value).startswith(key), info.value


def test_session_config_precedence(tmp_path):
    from agent.zenoh_config import session_config

    file = tmp_path / "z.json5"
    file.write_text('{mode: "client", connect: {endpoints: ["tcp/127.0.0.1:9"]}}')
    cfg = session_config(None, {})
    assert json.loads(cfg.get_json("listen/endpoints")) == [DEFAULT_ENDPOINT]
    assert json.loads(cfg.get_json("scouting/multicast/enabled")) is False
    assert json.loads(cfg.get_json("scouting/gossip/enabled")) is False
    env = {"ZENOH_CONFIG": str(file)}
    assert json.loads(session_config(None, env).get_json("mode")) == "client"
    from_keys = session_config({"listen": ["tcp/127.0.0.1:9999"]}, env)
    assert json.loads(from_keys.get_json("listen/endpoints")) == ["tcp/127.0.0.1:9999"]
    from_file = session_config({"config": file}, {})
    assert json.loads(from_file.get_json("mode")) == "client"
    assert json.loads(from_file.get_json("scouting/multicast/enabled")) is False
    with pytest.raises(ValueError, match="not found"):
        session_config({"config": tmp_path / "missing.json5"}, {})


def test_acl_shape():
    acl = robot_acl("r1", technicians=["alice"], fleet=["ops"])
    assert acl["enabled"] and acl["default_permission"] == "deny"
    rules = {r["id"]: r for r in acl["rules"]}
    assert rules["trigger-ask"]["key_exprs"] == ["selfcal/r1/trigger"]
    fleet = next(p for p in acl["policies"] if p["subjects"] == ["fleet"])
    assert not any("trigger" in r for r in fleet["rules"])
    assert all("put" not in r["messages"] for r in acl["rules"] if "ingress" in r["flows"])
    with pytest.raises(ValueError):
        robot_acl("r/1")
    with pytest.raises(ValueError):
        robot_acl("r1", technicians=["a:b"])
