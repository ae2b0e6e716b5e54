"""The dashboard's API on hostile input (found by a fuzz run): a 4xx naming what is wrong,
never a 500, and what a robot answers shown as strict JSON. In-process (Starlette's test
client); the service over real sockets is tests/test_fleet_e2e.py's."""

from __future__ import annotations

import json
import math
import re
from urllib.parse import quote

import pytest
from starlette.testclient import TestClient

from fleet import actions, jsontext
from fleet.ingest import decode
from fleet.store import Store
from fleet.views import Settings
from fleet.web.app import create_app

TOKEN = "t" * 24
AUTH = {"authorization": f"Bearer {TOKEN}"}
ROBOTS = ("r1", "ロボット", 'x"y')


@pytest.fixture
def app(tmp_path):
    store = Store(str(tmp_path / "fleet.sqlite"))
    for robot in ROBOTS:
        store.write([decode("calibration", robot, json.dumps(
            {"id": "cal-0", "accepted": True, "created": "2026-01-01T00:00:00+00:00"}).encode())])
    replies = {"trigger": {"accepted": True, "reason": "", "odd": math.nan}}
    client = TestClient(create_app(
        store, Settings(), tokens={TOKEN: "alice"},
        trigger=lambda robot, request: replies["trigger"],
        watch=lambda robot, limit: {"windows": [{"id": "w-1", "z_joint": math.inf}]}))
    return client, store


@pytest.mark.parametrize("query", ["limit=99999999999999999999", "limit=0", "limit=-3",
                                   "limit=%C2%B2", "limit=1e3"])
def test_a_count_beyond_reason_is_a_400_naming_it(app, query):
    client, _ = app
    r = client.get(f"/api/robots/r1/calibrations?{query}")
    assert r.status_code == 400 and "limit must be a positive integer" in r.json()["error"]


@pytest.mark.parametrize("robot", ROBOTS)
def test_the_csv_of_any_robot_id_downloads_under_its_name(app, robot):
    client, _ = app
    r = client.get(f"/api/robots/{quote(robot, safe='')}/calibrations.csv")
    assert r.status_code == 200 and "cal-0" in r.text
    disposition = r.headers["content-disposition"]
    fallback = disposition.split('filename="')[1].split('"')[0]
    assert disposition.isascii() and re.fullmatch(r"[A-Za-z0-9._-]+-calibrations\.csv", fallback)
    assert f"filename*=UTF-8''{quote(robot + '-calibrations.csv', safe='')}" in disposition


@pytest.mark.parametrize("body, says", [
    (b"[" * 100_000 + b"]" * 100_000, "nested too deeply"),
    (b'{"action": "calibrate", "seconds": 1' + b"0" * 400 + b"}", "'seconds', a positive"),
    (b'{"action": "calibrate", "seconds": NaN}', "NaN"),
    (b"\xff\xfe", "not UTF-8"),
    (b'{"action": "apply", "id": "\\ud800"}', "lone surrogate"),
])
def test_a_malformed_action_is_a_400_and_is_not_logged(app, body, says):
    client, store = app
    r = client.post("/api/robots/r1/actions", content=body, headers=AUTH)
    assert r.status_code == 400 and says in r.json()["error"]
    assert store.actions() == []


def test_what_a_robot_answers_is_shown_and_logged_as_strict_json(app):
    client, store = app
    r = client.post("/api/robots/r1/actions", content=b'{"action": "arm"}', headers=AUTH)
    assert r.status_code == 200 and r.json()["reply"]["odd"] is None
    assert store.actions()[0]["reply"]["odd"] is None
    w = client.get("/api/robots/r1/watch")
    assert w.status_code == 200 and w.json()["windows"][0]["z_joint"] is None


def test_strict_json_names_what_it_refuses():
    assert jsontext.loads(b'{"a": [1, 2]}') == ({"a": [1, 2]}, '{"a": [1, 2]}')
    assert jsontext.loads(b'{"a": NaN}', nan_as_null=True)[0] == {"a": None}
    for raw, says in ((b'{"a": Infinity}', "Infinity"), (b"\xef\xbb\xbf{}", "BOM"),
                      (b"[" * 50_000, "nested too deeply"), (b"\x80", "not UTF-8")):
        with pytest.raises(jsontext.NotJson, match=says):
            jsontext.loads(raw)
    assert jsontext.storable("\ud800") is None and jsontext.storable("r1") == "r1"
    assert jsontext.loads(b'["\\ud83d\\ude00", "\\\\ud800"]')[0] == ["\U0001f600", "\\ud800"]
    with pytest.raises(ValueError, match="'seconds', a positive number"):
        actions.trigger_request({"action": "calibrate", "seconds": 10**400})


def test_a_row_stored_before_surrogates_were_refused_takes_no_page_down(app):
    """A status kept by an older service with a lone surrogate escape in it: the API sends
    it back as the escape, for every robot's table and for the robot's own page."""
    from fleet.store import Event

    client, store = app
    store.write([Event("status", "old", "2026-01-01T00:00:00+00:00",
                       '{"state": "idle", "last_error": "\\ud800"}', {"state": "idle"})])
    fleet = client.get("/api/robots")
    assert fleet.status_code == 200 and "\\ud800" in fleet.text
    assert {r["robot"] for r in fleet.json()["robots"]} >= {"old", "r1"}
    one = client.get("/api/robots/old")
    assert one.status_code == 200 and one.json()["status"]["last_error"] == "\ud800"
