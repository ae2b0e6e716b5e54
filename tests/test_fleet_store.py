"""The fleet store on SQLite and on a real PostgreSQL server, and the payload checks."""

from __future__ import annotations

import itertools
import json
from datetime import UTC, datetime, timedelta

import pytest
from sqlalchemy import create_engine, text

from fleet import schema
from fleet.ingest import BadPayload, decode
from fleet.store import Event, Store, database_url
from fleet.views import Settings, alerts_of, calibrations_csv, summaries
from tests.pg_harness import postgres

_db_names = itertools.count()


@pytest.fixture(scope="module")
def pg_server():
    with postgres() as url:
        yield url


@pytest.fixture(params=["sqlite", "postgresql"])
def db(request, tmp_path):
    """A fresh, empty database URL of each kind."""
    if request.param == "sqlite":
        yield str(tmp_path / "fleet.sqlite")
        return
    server = request.getfixturevalue("pg_server")
    name = f"fleet_{next(_db_names)}"
    admin = create_engine(database_url(server), isolation_level="AUTOCOMMIT")
    with admin.connect() as conn:
        conn.execute(text(f"CREATE DATABASE {name}"))
    yield server.rsplit("/", 1)[0] + "/" + name
    with admin.connect() as conn:
        conn.execute(text(f"DROP DATABASE {name} WITH (FORCE)"))
    admin.dispose()


def payload(**body) -> bytes:
    return json.dumps({"schema": 1, **body}, separators=(",", ":")).encode()


def status(robot: str, when: str, state: str = "idle", cal: str | None = "cal-0") -> Event:
    return decode("status", robot, payload(robot=robot, time=when, state=state, calibration=cal))


def calibration(robot: str, cal_id: str, created: str, accepted: bool = True, **extra) -> Event:
    return decode("calibration", robot, payload(
        robot=robot, id=cal_id, accepted=accepted, created=created, reasons=[] if accepted else
        ["residual too high"], parameters={"wheel_diameter": 0.1522, "laser_yaw": 0.0012},
        uncertainty={"wheel_diameter": 2e-5, "laser_yaw": 2e-4}, **extra))


def iso(seconds: float) -> str:
    return (datetime(2026, 1, 1, tzinfo=UTC) + timedelta(seconds=seconds)).isoformat()


def test_entries_are_kept_verbatim_once(db):
    store = Store(db)
    raw = payload(robot="r1", id="cal-7", accepted=True, created=iso(0),
                  parameters={"laser_yaw": 0.00123456789012345}, extra={"nested": [1, 2.5]})
    ev = decode("calibration", "r1", raw)
    assert store.write([ev, ev]) == {"calibrations": 1, "drift": 0}
    assert store.write([ev]) == {"calibrations": 0, "drift": 0}
    assert store.calibrations("r1") == [json.loads(raw)]
    store.close()


def test_newest_result_and_the_calibration_in_force(db):
    store = Store(db)
    store.write([calibration("r1", "cal-0", iso(0)),
                 calibration("r1", "cal-1", iso(100), accepted=False),
                 status("r1", iso(200), cal="cal-0"), calibration("r2", "cal-0", iso(50))])
    [r1, r2] = summaries(store, Settings(stale_days=1e6), now=datetime(2026, 1, 2, tzinfo=UTC))
    assert r1["in_force"]["id"] == "cal-0" and r1["last_result"]["id"] == "cal-1"
    assert [a["kind"] for a in r1["alerts"]] == ["offline", "rejected"]
    assert r2["status"] is None and r2["in_force"] is None
    assert "stale" in [a["kind"] for a in r2["alerts"]]
    assert [e["id"] for e in store.calibrations("r1")] == ["cal-1", "cal-0"]
    store.close()


def test_status_history_is_downsampled_and_pruned(db):
    store = Store(db, status_every_s=60, retention_days=1)
    events = [status("r1", iso(t)) for t in range(0, 600, 1)]  # 10 min at 1 Hz
    events.insert(300, status("r1", iso(299.5), state="calibrating"))
    store.write(events)
    kept = store.status_history("r1")
    assert [s["time"] for s in kept][:2] == [iso(0), iso(60)]
    assert "calibrating" in [s["state"] for s in kept]
    assert 10 <= len(kept) <= 13  # one a minute, plus the state changes
    assert store.robot("r1")["status"]["time"] == iso(599)
    assert store.prune(now=datetime(2026, 1, 1, tzinfo=UTC) + timedelta(days=1, minutes=5)) > 0
    assert all(s["time"] >= iso(300) for s in store.status_history("r1"))
    store.close()


def test_reopening_keeps_everything_and_the_schema_version(db):
    store = Store(db)
    store.write([calibration("r1", "cal-0", iso(0)), status("r1", iso(1))])
    store.close()
    again = Store(db)
    assert again.version == schema.VERSION
    assert [e["id"] for e in again.calibrations("r1")] == ["cal-0"]
    assert again.write([calibration("r1", "cal-0", iso(0))])["calibrations"] == 0
    again.close()


def test_migrations_run_in_order_and_a_newer_database_is_refused(db, monkeypatch):
    Store(db).close()
    ran = []
    monkeypatch.setattr(schema, "MIGRATIONS", [*schema.MIGRATIONS, lambda conn: ran.append(2)])
    monkeypatch.setattr(schema, "VERSION", 2)
    assert Store(db).version == 2 and ran == [2]
    assert Store(db).version == 2 and ran == [2]  # not again
    monkeypatch.setattr(schema, "MIGRATIONS", schema.MIGRATIONS[:1])
    monkeypatch.setattr(schema, "VERSION", 1)
    with pytest.raises(ValueError, match="newer than this selfcal"):
        Store(db)


def test_drift_events_are_kept_once(db):
    store = Store(db)
    raw = payload(robot="r1", drifted=["laser_yaw"], z={"laser_yaw": 75.0},
                  estimate={"laser_yaw": 0.027}, in_force="cal-0", since=iso(10),
                  watch=["w-1", "w-2"], mode="propose", applied=None)
    ev = decode("drift", "r1", raw)
    assert store.write([ev, ev])["drift"] == 1 and store.write([ev])["drift"] == 0
    assert store.drifts("r1") == [json.loads(raw)]
    store.write([calibration("r1", "cal-0", iso(0)), status("r1", iso(20))])
    [robot] = summaries(store, Settings(stale_days=1e6), now=datetime(2026, 1, 2, tzinfo=UTC))
    assert [a for a in robot["alerts"] if a["kind"] == "drift"][0]["message"] == (
        "drift confirmed: laser_yaw")
    store.write([calibration("r1", "cal-1", iso(30))])  # a recalibration after the drift
    [robot] = summaries(store, Settings(stale_days=1e6), now=datetime(2026, 1, 2, tzinfo=UTC))
    assert "drift" not in [a["kind"] for a in robot["alerts"]]
    store.close()


def test_sqlite_runs_in_wal_mode(tmp_path):
    store = Store(str(tmp_path / "f.sqlite"))
    with store.engine.connect() as conn:
        assert conn.execute(text("PRAGMA journal_mode")).scalar() == "wal"
    store.close()


@pytest.mark.parametrize("bad, why", [
    ("mysql://x/y", "file path, sqlite"),
    ("/nonexistent-dir/fleet.sqlite", "does not exist"),
])
def test_a_bad_db_argument_says_why(bad, why):
    with pytest.raises(ValueError, match=why):
        database_url(bad)


def test_postgres_urls_use_psycopg():
    assert database_url("postgresql://u@h/db") == "postgresql+psycopg://u@h/db"
    assert database_url("postgres://u@h/db") == "postgresql+psycopg://u@h/db"


@pytest.mark.parametrize("kind, raw, why", [
    ("status", b"{not json", "not JSON"),
    ("status", b"\xff\xfe", "not JSON"),
    ("status", b"[1, 2]", "not a JSON object"),
    ("status", b'{"schema": 1, "robot": "r1"}', "needs a 'state'"),
    ("status", b'{"schema": 1, "robot": "r2", "state": "idle"}', "on robot 'r1'"),
    ("calibration", b'{"schema": 1, "id": "c"}', "'accepted'"),
    ("calibration", b'{"schema": 1, "id": 3, "accepted": true}', "'id' string"),
    ("drift", b'{"schema": 1, "z": {}}', "needs 'drifted'"),
    ("drift", b'{"schema": 1, "drifted": ["laser_yaw"]}', "'since' or 'watch'"),
    ("drift", b'{"drifted": [], "watch": 5}', "'since' or 'watch'"),
    ("drift", b'{"drifted": [], "since": {"a": 1}}', "'since' or 'watch'"),
    ("drift", b'{"drifted": [], "since": 1' + b"0" * 400 + b'}', "'since' or 'watch'"),
    # What json.loads would take from bytes, and the store could not read back or hold:
    ("calibration", b'\xef\xbb\xbf{"id": "c", "accepted": true}', "BOM"),
    ("status", '{"state": "idle"}'.encode("utf-32-le"), "not JSON"),
    ("status", '{"state": "idle"}'.encode("utf-16"), "not UTF-8"),
    ("status", b'{"state": "idle", "drivers": {"odom": {"rate_hz": NaN}}}', "NaN"),
    ("status", b'{"state": "idle", "x": ' + b"[" * 100_000 + b"]" * 100_000 + b"}",
     "nested too deeply"),
    ("status", b'{"state": "\\ud800"}', "lone surrogate"),
    ("calibration", b'{"id": "c", "accepted": true, "reasons": ["\\udc00"]}', "lone surrogate"),
    ("status", b'{"state": "idle", "last_error": "\\ud800"}', "lone surrogate"),
])
def test_bad_payloads_are_refused_with_a_reason(kind, raw, why):
    with pytest.raises(BadPayload, match=why):
        decode(kind, "r1", raw)


def test_alerts_offline_rejected_stale():
    now = datetime(2026, 6, 1, tzinfo=UTC)
    robot = {"robot": "r1", "alive": True, "last_seen": iso(0), "alive_changed": iso(0),
             "in_force": {"id": "cal-0", "created": iso(0)}, "drift": None,
             "last_result": {"id": "cal-0", "accepted": True, "created": iso(0)}}
    assert alerts_of(robot, Settings(stale_days=365), now) == []
    [stale] = alerts_of(robot, Settings(stale_days=30), now)
    assert stale["kind"] == "stale" and "151 days old" in stale["message"]


def test_csv_has_a_row_per_entry_with_parameters_and_sigmas():
    rows = calibrations_csv([
        {"id": "c1", "created": iso(0), "accepted": False, "reasons": ["a", "b"],
         "parameters": {"laser_yaw": 0.001}, "uncertainty": {"laser_yaw": 1e-4}},
        {"id": "c0", "created": iso(-5), "accepted": True, "parameters": {}},
    ]).splitlines()
    assert rows[0] == "id,created,accepted,trigger,job,reasons,laser_yaw,laser_yaw_sigma"
    assert rows[1].startswith("c1,") and rows[1].endswith(",a; b,0.001,0.0001")
    assert len(rows) == 3


def test_a_drift_the_status_carries_raises_the_alert_without_its_event(db):
    """A drift put while the service was down still shows: the status's watch carries it."""
    store = Store(db)
    watch = {"mode": "propose", "last": {"id": "w-9", "verdict": "drift", "at": iso(40),
                                         "drifted": ["laser_x"]},
             "drift": {"drifted": ["laser_x"], "z": {"laser_x": 9.0}, "since": iso(30),
                       "watch": ["w-8", "w-9"], "mode": "propose", "applied": None,
                       "at": iso(41)}, "running": None}
    raw = payload(robot="r1", time=iso(50), state="recording", calibration="cal-0",
                  watch=watch)
    store.write([calibration("r1", "cal-0", iso(0)), decode("status", "r1", raw)])
    [robot] = summaries(store, Settings(stale_days=1e6), now=datetime(2026, 1, 2, tzinfo=UTC))
    assert robot["drift"] is None  # no drift event stored ...
    [alert] = [a for a in robot["alerts"] if a["kind"] == "drift"]  # ... but the alert is up
    assert alert["message"] == "drift confirmed: laser_x" and alert["since"] == iso(30)
    store.close()


def test_a_status_is_kept_in_the_history_when_its_batch_is_written_again(db):
    """A batch that fails in the database is written again (the ingest retries): the
    statuses it would have kept in the history are kept then, not forgotten."""
    store = Store(db)
    unstorable = Event("calibration", "r2", iso(0), "{}", {"id": {"not": "text"},
                                                         "accepted": True, "created": iso(0)})
    with pytest.raises(Exception):  # noqa: B017 - the database's own error type
        store.write([status("r1", iso(0)), unstorable])
    store.write([status("r1", iso(0))])
    assert len(store.status_history("r1")) == 1


def test_an_event_the_store_cannot_hold_loses_no_other(db, monkeypatch):
    import fleet.ingest as ingest

    monkeypatch.setattr(ingest, "RETRY_S", 0.0)
    store = Store(db)
    unstorable = Event("calibration", "r2", iso(0), "{}", {"id": {"not": "text"},
                                                         "accepted": True, "created": iso(0)})
    batch = [status("r1", iso(0)), unstorable, calibration("r1", "cal-1", iso(1))]
    ingest.Ingest(None, store)._write(batch)
    assert [e["id"] for e in store.calibrations("r1")] == ["cal-1"]
    assert len(store.status_history("r1")) == 1 and store.robot("r1") is not None


def test_a_row_an_older_service_stored_unreadable_takes_no_page_down(db):
    """Before strict reading a BOM or UTF-32 payload was stored as it came; such a row is
    skipped when read, the others are returned."""
    store = Store(db)
    store.write([calibration("r1", "cal-1", iso(1)), status("r1", iso(1))])
    store.write([Event("calibration", "r1", iso(2), '\ufeff{"id": "cal-2"}',
                       {"id": "cal-2", "accepted": True, "created": iso(2)}),
                 Event("status", "r2", iso(2), '{"state": "idle"', {"state": "idle"})])
    assert [e["id"] for e in store.calibrations("r1")] == ["cal-1"]
    assert store.calibration("r1", "cal-2") is None
    assert "r1" not in store.last_calibrations()  # its newest is the unreadable one
    assert {r["robot"]: r["status"] for r in store.robots()}["r2"] is None
