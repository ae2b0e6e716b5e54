"""What the service hears on Zenoh, checked and handed to the store by one writer thread.

Subscribes to ``selfcal/*/status``, ``selfcal/*/calibration``, ``selfcal/*/drift`` and the
liveliness ``selfcal/*/alive`` (tokens already there included). When a robot appears, its
``selfcal/R/calibration/history`` is queried so that nothing published while the service
was down is missed (the store keeps each id once). A payload that is not a JSON object of
the agent's schema is counted (``bad``) and skipped. Zenoh callbacks only decode and queue.
"""

from __future__ import annotations

import heapq
import json
import logging
import queue
import threading
import time
from collections import Counter, deque
from datetime import UTC, datetime
from typing import Any

from fleet import jsontext
from fleet.store import Event, Store, now_iso

log = logging.getLogger(__name__)
PREFIX = "selfcal"
KINDS = ("status", "calibration", "drift")
PRUNE_EVERY_S = 3600.0
MAX_HISTORY = 1000  # the agent's largest history limit
BACKFILL_TRIES = 6  # a robot whose history query got no answer is asked again: 1, 2, 4... s
BACKFILL_WORKERS = 4
RETRY_S = 1.0  # between the writes of a batch the store refused
ALONE_GIVE_UP = 20  # events of a refused batch that fail alone, none written: the store is down


class BadPayload(ValueError):
    """A payload the service cannot use; the message says why."""


def _robot_of(key: str) -> str | None:
    parts = key.split("/")
    return parts[1] if len(parts) >= 3 and parts[0] == PREFIX and parts[1] else None


def decode(kind: str, robot: str, raw: bytes) -> Event:
    """The event of one payload on ``selfcal/robot/kind``, or BadPayload (strict JSON:
    fleet.jsontext; its text is kept verbatim)."""
    try:
        body, text = jsontext.loads(raw)
    except jsontext.NotJson as exc:
        raise BadPayload(str(exc)) from None
    if not isinstance(body, dict):
        raise BadPayload(f"not a JSON object but {type(body).__name__}")
    if body.get("robot", robot) != robot:
        raise BadPayload(f"robot {body.get('robot')!r} on robot {robot!r}'s key")
    return event_of(kind, robot, body, text)


def event_of(kind: str, robot: str, body: dict[str, Any], text: str) -> Event:
    """The event of a decoded payload (``text``: its JSON, kept verbatim). Every field the
    store puts in a column of its own is a string it can hold, or the payload is refused."""
    stamp = jsontext.storable(body.get("time") if kind == "status" else body.get("created"))
    when = stamp if stamp is not None and _iso(stamp) else now_iso()
    if kind == "status":
        state = jsontext.storable(body.get("state"))
        if state is None:
            raise BadPayload("a status needs a 'state' string")
        return Event("status", robot, when, text,
                     {"state": state, "calibration": jsontext.storable(body.get("calibration"))})
    if kind == "calibration":
        cal_id = jsontext.storable(body.get("id"))
        if cal_id is None or not isinstance(body.get("accepted"), bool):
            raise BadPayload("a calibration entry needs an 'id' string and 'accepted' true/false")
        created = jsontext.storable(body.get("created")) or when
        return Event("calibration", robot, when, text,
                     {"id": cal_id, "accepted": body["accepted"], "created": created})
    if kind == "drift":
        since, watch = jsontext.storable(body.get("since")), body.get("watch")
        windows = watch if isinstance(watch, list) else []
        if not isinstance(body.get("drifted"), list) or not (
                since is not None or isinstance(watch, list)):
            raise BadPayload("a drift event needs 'drifted' and 'since' or 'watch'")
        key = jsontext.storable(f"{since}|{','.join(map(str, windows))}")
        if key is None:
            raise BadPayload("a drift event's watch windows are not text a database holds")
        return Event("drift", robot, since or when, text, {"key": key, "since": since})
    raise BadPayload(f"unknown kind {kind!r}")


def _iso(text: str) -> datetime | None:
    try:
        when = datetime.fromisoformat(text)
    except ValueError:
        return None
    return when if when.tzinfo else when.replace(tzinfo=UTC)


class Ingest:
    """Subscriptions on ``session`` feeding ``store``; ``start()``, then ``close()``."""

    def __init__(self, session: Any, store: Store, *, backfill_limit: int = 200,
                 query_timeout: float = 5.0, batch_s: float = 0.2) -> None:
        self.session = session
        self.store = store
        self.backfill_limit = backfill_limit
        self.query_timeout = query_timeout
        self.batch_s = batch_s
        self.heard: Counter[str] = Counter()
        self.bad: Counter[str] = Counter()
        self.written: Counter[str] = Counter()
        self.backfills: Counter[str] = Counter()  # history queries: retried, failed
        self.lags: deque[float] = deque(maxlen=200_000)  # status time to commit, seconds
        self._events: queue.Queue[Event | None] = queue.Queue()
        self._backfills: queue.Queue[tuple[str, int] | None] = queue.Queue()
        self._retries: list[tuple[float, str, int]] = []  # (due, robot, attempt), a heap
        self._retry_due = threading.Condition()
        self._alive: set[str] = set()
        self._lock = threading.Lock()
        self._subs: list[Any] = []
        self._threads: list[threading.Thread] = []
        self._stopping = threading.Event()

    # -- lifecycle ----------------------------------------------------------------------
    def start(self) -> None:
        self._threads = [threading.Thread(target=self._write_loop, name="fleet-writer"),
                         threading.Thread(target=self._retry_loop, name="fleet-retry")]
        self._threads += [threading.Thread(target=self._backfill_loop, name=f"fleet-backfill-{k}")
                          for k in range(BACKFILL_WORKERS)]
        for thread in self._threads:
            thread.start()
        declare = self.session.declare_subscriber
        self._subs = [declare(f"{PREFIX}/*/{kind}", self._handler(kind)) for kind in KINDS]
        self._subs.append(self.session.liveliness().declare_subscriber(
            f"{PREFIX}/*/alive", self._on_alive, history=True))

    def close(self) -> None:
        """Undeclare, write what is queued, stop the threads (idempotent)."""
        for sub in self._subs:
            sub.undeclare()
        self._subs = []
        self._stopping.set()
        with self._retry_due:
            self._retry_due.notify_all()
        for _ in range(BACKFILL_WORKERS):
            self._backfills.put(None)
        self._events.put(None)
        for thread in self._threads:
            thread.join(30)
        self._threads = []

    def stats(self) -> dict[str, Any]:
        lags = sorted(self.lags)

        def pct(q: float) -> float | None:
            return lags[min(len(lags) - 1, int(q * len(lags)))] if lags else None

        with self._lock:
            return {"heard": dict(self.heard), "bad": dict(self.bad),
                    "written": dict(self.written), "backfill": dict(self.backfills),
                    "queued": self._events.qsize(),
                    "status_lag_s": {"p50": pct(0.5), "p99": pct(0.99), "n": len(lags)}}

    # -- zenoh callbacks ----------------------------------------------------------------
    def _handler(self, kind: str):
        def on_sample(sample: Any) -> None:
            key = str(sample.key_expr)
            robot = _robot_of(key)
            self._count(self.heard, kind)
            try:
                if robot is None:
                    raise BadPayload(f"key {key} names no robot")
                self._events.put(decode(kind, robot, sample.payload.to_bytes()))
            except BadPayload as exc:
                self._count(self.bad, kind)
                log.warning("skipped a payload on %s: %s", key, exc)
            except Exception:  # nothing a robot sends may break the subscription
                self._count(self.bad, kind)
                log.exception("skipped a payload on %s that could not be decoded", key)

        return on_sample

    def _on_alive(self, sample: Any) -> None:
        robot = _robot_of(str(sample.key_expr))
        if robot is None:
            return
        alive = "DELETE" not in str(sample.kind)
        self._count(self.heard, "alive")
        self._events.put(Event("alive", robot, now_iso(), alive=alive))
        with self._lock:
            (self._alive.add if alive else self._alive.discard)(robot)
        if alive:
            self._backfills.put((robot, 0))

    def _count(self, counter: Counter[str], kind: str) -> None:
        with self._lock:
            counter[kind] += 1

    # -- threads ------------------------------------------------------------------------
    def _backfill_loop(self) -> None:
        """Backfill robots as they appear (several at once: a query may wait its timeout)."""
        while (item := self._backfills.get()) is not None:
            robot, attempt = item
            try:
                answered = self.backfill(robot)
            except Exception:  # a failed query must not stop the next robot's
                log.exception("history backfill of %s", robot)
                answered = False
            if answered:
                continue
            with self._lock:
                still_here = robot in self._alive
            if not still_here:
                continue  # it left: asked again when it comes back
            if attempt < BACKFILL_TRIES - 1:
                self._count(self.backfills, "retried")
                with self._retry_due:
                    heapq.heappush(self._retries, (time.monotonic() + min(60.0, 2.0 ** attempt),
                                                   robot, attempt + 1))
                    self._retry_due.notify()
            else:
                self._count(self.backfills, "failed")
                log.warning("no history from %s after %d tries", robot, BACKFILL_TRIES)

    def _retry_loop(self) -> None:
        """Hand each retry back to the backfill workers when it is due."""
        with self._retry_due:
            while not self._stopping.is_set():
                now = time.monotonic()
                while self._retries and self._retries[0][0] <= now:
                    _, robot, attempt = heapq.heappop(self._retries)
                    self._backfills.put((robot, attempt))
                wait = self._retries[0][0] - now if self._retries else None
                self._retry_due.wait(wait)

    def backfill(self, robot: str) -> bool:
        """Query a robot's calibration history, queue its entries; whether it answered.

        A robot seen before is asked for what it made since its newest stored entry; a new
        one for its last ``backfill_limit`` entries.
        """
        newest = self.store.newest_created(robot)
        query = (f"since={newest};limit={MAX_HISTORY}" if newest and _iso(newest)
                 else f"limit={self.backfill_limit}")
        selector = f"{PREFIX}/{robot}/calibration/history?{query}"
        answered = False
        for reply in self.session.get(selector, timeout=self.query_timeout):
            if reply.ok is None:
                continue
            answered = True
            self._count(self.heard, "history")
            self._count(self.backfills, "answered")
            try:
                body, _ = jsontext.loads(reply.ok.payload.to_bytes())
                entries = body.get("entries") if isinstance(body, dict) else None
                if not isinstance(entries, list):
                    raise BadPayload("a history reply needs an 'entries' list")
            except ValueError as exc:  # NotJson and BadPayload
                self._count(self.bad, "history")
                log.warning("skipped %s's history reply: %s", robot, exc)
                continue
            for entry in entries:
                try:
                    if not isinstance(entry, dict):
                        raise BadPayload("a history entry is not an object")
                    if entry.get("robot", robot) != robot:
                        raise BadPayload(f"an entry of robot {entry.get('robot')!r}")
                    text = json.dumps(entry, separators=(",", ":"))
                    self._events.put(event_of("calibration", robot, entry, text))
                except BadPayload as exc:
                    self._count(self.bad, "history")
                    log.warning("skipped an entry of %s's history: %s", robot, exc)
        return answered

    def _write_loop(self) -> None:
        done, next_prune = False, 0.0
        while not done:
            if time.monotonic() >= next_prune:
                next_prune = time.monotonic() + PRUNE_EVERY_S
                try:
                    self.store.prune()
                except Exception:
                    log.exception("pruning the status history")
            first = self._events.get()
            batch: list[Event] = []
            if first is None:
                done = True
            else:
                batch.append(first)
            end = time.monotonic() + self.batch_s
            while not done and len(batch) < 20_000 and (left := end - time.monotonic()) > 0:
                try:
                    item = self._events.get(timeout=left)
                except queue.Empty:
                    break
                if item is None:
                    done = True
                else:
                    batch.append(item)
            if batch:
                self._write(batch)

    def _write(self, batch: list[Event]) -> None:
        for attempt in range(5):
            try:
                new = self.store.write(batch)
                break
            except Exception:
                log.exception("store write failed (attempt %d)", attempt + 1)
                time.sleep(RETRY_S)
        else:
            alone = self._write_alone(batch)
            if alone is None:
                return
            new = alone
        committed = datetime.now(UTC)
        with self._lock:
            for kind, count in new.items():
                self.written[kind] += count
            for ev in batch:
                if ev.kind == "status" and (when := _iso(ev.time)) is not None:
                    self.lags.append((committed - when).total_seconds())

    def _write_alone(self, batch: list[Event]) -> dict[str, int] | None:
        """Each event of a batch the store refused, written alone: one the store cannot hold
        is dropped (and logged) without the others. None when none could be written."""
        total: dict[str, int] = {}
        dropped = written = 0
        for event in batch:
            if dropped >= ALONE_GIVE_UP and not written:  # the store holds nothing: it is down
                dropped = len(batch)
                break
            try:
                for name, count in self.store.write([event]).items():
                    total[name] = total.get(name, 0) + count
                written += 1
            except Exception as exc:  # noqa: BLE001 - whatever the database says of it
                dropped += 1
                log.error("dropped a %s event of %s the store cannot hold: %s",
                          event.kind, event.robot, exc)
        if dropped:
            log.error("dropped %d of %d events after 5 failed writes of their batch",
                      dropped, len(batch))
        return total if dropped < len(batch) else None
