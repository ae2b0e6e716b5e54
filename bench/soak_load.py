"""The soak bench's load process: Zenoh client sessions, subscribers on ``selfcal/R/**``
and queries at a fixed total rate, one in 20 a bad trigger that must be refused.

Run by ``bench.bench_zenoh_soak`` as ``python -m bench.soak_load CONFIG_JSON OUT``; prints
``ready`` once subscribed, writes its report (every query's kind, time, latency and whether
the answer was right; what each subscriber received) to OUT.
"""

from __future__ import annotations

import json
import sys
import threading
import time
from pathlib import Path
from typing import Any

import zenoh

from agent.api import robot_keys
from agent.zenoh_config import client_config

QUERY_TIMEOUT_S = 2.0
BAD_TRIGGERS: list[bytes] = [
    b"not json",
    b'{"action": "explode"}',
    b'{"action": "calibrate", "seconds": -5}',
    b'{"action": "apply", "id": "no-such-id"}',  # well-formed: refused by the main loop
]



def _open_client(endpoint: str, timeout: float = 20.0) -> Any:
    deadline = time.monotonic() + timeout
    while True:
        try:
            return zenoh.open(client_config([endpoint], timeout=1.0))
        except zenoh.ZError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)


def _first_reply(session: Any, key: str, payload: bytes | None) -> tuple[float | None, Any]:
    """(seconds to the first reply or None, (ok, body)) of one get."""
    t0 = time.perf_counter()
    for reply in session.get(key, payload=payload, timeout=QUERY_TIMEOUT_S):
        dt = time.perf_counter() - t0
        ok = reply.ok is not None
        sample = reply.ok if ok else reply.err
        try:
            body = json.loads(bytes(sample.payload.to_bytes()))
        except (ValueError, AttributeError):
            body = None
        if not ok and body is None:  # zenoh's own "Timeout" error: not an answer
            return None, (False, None)
        return dt, (ok, body)
    return None, (False, None)


def _correct(kind: str, ok: bool, body: Any) -> bool:
    if not isinstance(body, dict):
        return False
    if kind == "status":
        return ok and "state" in body and "recorder" in body
    if kind == "calibration":
        return ok and "id" in body or not ok and body.get("reason") == "no calibration in force"
    if kind == "history":
        return ok and isinstance(body.get("entries"), list)
    # A bad trigger: refused (an error reply when malformed, an answer when the loop refuses)
    return body.get("accepted") is False


def load_worker(cfg: dict[str, Any], out: Path) -> int:
    """The load: sessions, subscribers, queries for cfg['seconds']; results into ``out``."""
    keys = robot_keys(cfg["robot"])
    sessions = [_open_client(cfg["endpoint"]) for _ in range(cfg["sessions"])]
    lock = threading.Lock()
    received: list[dict[str, int]] = [{} for _ in range(cfg["subscribers"])]

    def counter(i: int):
        def on_sample(sample: Any) -> None:
            key = str(sample.key_expr).rsplit("/", 1)[-1]
            with lock:
                received[i][key] = received[i].get(key, 0) + 1

        return on_sample

    subs = [
        sessions[i % len(sessions)].declare_subscriber(f"selfcal/{cfg['robot']}/**", counter(i))
        for i in range(cfg["subscribers"])
    ]
    plan = [("status", keys.status, None), ("calibration", keys.calibration, None),
            ("history", keys.history + "?limit=5", None)]
    results: list[tuple[str, float, float | None, bool]] = []  # kind, t, latency, correct
    errors: list[str] = []
    start = time.monotonic() + 0.5
    stop_at = start + cfg["seconds"]
    per_session = cfg["rate"] / len(sessions)

    def querier(index: int, session: Any) -> None:
        n = 0
        due = start + index / cfg["rate"]  # the sessions' queries interleave
        while due < stop_at:
            time.sleep(max(0.0, due - time.monotonic()))
            k = n * len(sessions) + index  # a global sequence number
            if k % 20 == 19:
                kind, key, payload = "bad trigger", keys.trigger, BAD_TRIGGERS[k // 20 % 4]
            else:
                kind, key, payload = plan[k % 3]
            latency, (ok, body) = _first_reply(session, key, payload)
            good = latency is not None and _correct(kind, ok, body)
            with lock:
                results.append((kind, due - start, latency, good))
                if latency is not None and not good and len(errors) < 10:
                    errors.append(f"{kind}: {'ok' if ok else 'err'} {str(body)[:200]}")
            n += 1
            due += 1.0 / per_session

    threads = [threading.Thread(target=querier, args=(i, s), daemon=True)
               for i, s in enumerate(sessions)]
    print("ready", flush=True)
    for t in threads:
        t.start()
    for t in threads:
        t.join(cfg["seconds"] + 10 * QUERY_TIMEOUT_S)
    time.sleep(0.5)
    with lock:
        report = {"results": results, "errors": errors, "received": [dict(r) for r in received]}
    for sub in subs:
        sub.undeclare()
    for session in sessions:
        session.close()
    out.write_text(json.dumps(report), encoding="utf-8")
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m bench.soak_load CONFIG_JSON OUT``."""
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 2:
        print("usage: python -m bench.soak_load CONFIG_JSON OUT", file=sys.stderr)
        return 2
    return load_worker(json.loads(argv[0]), Path(argv[1]))


if __name__ == "__main__":
    sys.exit(main())
