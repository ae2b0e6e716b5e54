"""`selfcal fleet` and `selfcal router`: bad input exits 2 naming what was wrong; the parsers."""

from __future__ import annotations

import socket

import pytest

from agent.rig import free_port
from fleet.actions import load_tokens, trigger_request, who
from fleet.service import parse_http
from tests.zenoh_harness import selfcal


@pytest.mark.parametrize("args, why", [
    (["--http", "localhost"], "--http must be HOST:PORT"),
    (["--http", "127.0.0.1:99999"], "--http must be HOST:PORT"),
    (["--db", "mysql://u@h/db"], "--db must be a file path"),
    (["--db", "/no/such/dir/fleet.sqlite"], "does not exist"),
    (["--token-file", "/no/such/tokens"], "--token-file /no/such/tokens"),
    (["--connect", "not-an-endpoint"], "--connect must be an endpoint"),
    (["--stale-days", "-3"], "--stale-days: must be a positive number"),
    (["--listen", "tcp/127.0.0.1:1", "--connect", "tcp/127.0.0.1:2"], "not allowed with"),
])
def test_fleet_bad_input_exits_2(tmp_path, args, why):
    proc = selfcal("fleet", "--db", str(tmp_path / "f.sqlite"), *args)
    assert proc.returncode == 2, proc.stderr
    assert why in proc.stderr


def test_fleet_without_a_router_exits_4(tmp_path):
    proc = selfcal("fleet", "--connect", f"tcp/127.0.0.1:{free_port()}", "--db",
                   str(tmp_path / "f.sqlite"), "--http", f"127.0.0.1:{free_port()}", timeout=60)
    assert proc.returncode == 4, proc.stderr
    assert "nothing reachable" in proc.stderr


def test_router_bad_endpoint_and_a_busy_port_exit_2():
    proc = selfcal("router", "--listen", "nonsense")
    assert proc.returncode == 2 and "endpoint" in proc.stderr, proc.stderr
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        proc = selfcal("router", "--listen", f"tcp/127.0.0.1:{port}", timeout=60)
    assert proc.returncode == 2 and "cannot start the router" in proc.stderr, proc.stderr


@pytest.mark.parametrize("text, why", [
    ("", "no 'NAME TOKEN' line"),
    ("# only a comment\n", "no 'NAME TOKEN' line"),
    ("alice\n", "line 1: expected 'NAME TOKEN'"),
    ("alice a b c\n", "line 1: expected 'NAME TOKEN'"),
    ("alice short\n", "shorter than 16"),
    ("alice 0123456789abcdef\nbob 0123456789abcdef\n", "line 2: token repeated"),
])
def test_bad_token_files_say_which_line(tmp_path, text, why):
    path = tmp_path / "tokens"
    path.write_text(text)
    with pytest.raises(ValueError, match=why):
        load_tokens(path)


def test_tokens_name_the_technician(tmp_path):
    path = tmp_path / "tokens"
    path.write_text("alice 0123456789abcdef\n\nbob fedcba9876543210\n")
    tokens = load_tokens(path)
    assert who(tokens, "Bearer fedcba9876543210") == "bob"
    assert who(tokens, "Bearer 0123456789abcdeX") is None
    assert who(tokens, "Basic 0123456789abcdef") is None
    assert who(None, "Bearer 0123456789abcdef") is None


@pytest.mark.parametrize("body, why", [
    ([], "JSON object"),
    ({}, "action must be one of"),
    ({"action": "reboot"}, "action must be one of"),
    ({"action": "calibrate"}, "positive number"),
    ({"action": "calibrate", "seconds": -5}, "positive number"),
    ({"action": "calibrate", "seconds": True}, "positive number"),
    ({"action": "calibrate", "seconds": float("nan")}, "positive number"),
    ({"action": "apply"}, "apply needs 'id'"),
    ({"action": "apply", "id": ""}, "apply needs 'id'"),
])
def test_bad_action_requests_are_refused(body, why):
    with pytest.raises(ValueError, match=why):
        trigger_request(body)


def test_action_requests_are_the_agents_trigger_payloads():
    assert trigger_request({"action": "calibrate", "seconds": 90}) == {
        "schema": 1, "action": "calibrate", "seconds": 90.0}
    assert trigger_request({"action": "apply", "id": "cal-3"}) == {
        "schema": 1, "action": "apply", "id": "cal-3"}
    assert trigger_request({"action": "arm", "extra": 1}) == {"schema": 1, "action": "arm"}


@pytest.mark.parametrize("text, expected", [
    ("127.0.0.1:8088", ("127.0.0.1", 8088)), ("[::1]:80", ("::1", 80)),
    ("0.0.0.0:0", ("0.0.0.0", 0)),
])
def test_parse_http(text, expected):
    assert parse_http(text) == expected


@pytest.mark.parametrize("text", ["", "8088", ":8088", "host:", "host:port", "h:-1", "h:70000"])
def test_parse_http_refuses(text):
    with pytest.raises(ValueError, match="HOST:PORT"):
        parse_http(text)
