"""The running service: a store, a Zenoh session with the ingest, and the web app on uvicorn.

``serve`` blocks until SIGTERM/SIGINT (uvicorn's handlers), then stops the ingest (writing
what it queued), closes the session and the database; SIGTERM then returns 0.
"""

from __future__ import annotations

import logging
import signal
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import uvicorn
import zenoh

from fleet import actions, views
from fleet.ingest import Ingest
from fleet.live import watch_windows
from fleet.store import Store
from fleet.web.app import create_app

log = logging.getLogger(__name__)


class ServiceError(Exception):
    """The service cannot start; ``code`` is the exit code (2 bad input, 4 unreachable)."""

    def __init__(self, message: str, code: int) -> None:
        super().__init__(message)
        self.code = code


def parse_http(text: str) -> tuple[str, int]:
    """``HOST:PORT`` (``[::1]:8088`` for IPv6) or ValueError."""
    host, sep, port = text.rpartition(":")
    host = host[1:-1] if host.startswith("[") and host.endswith("]") else host
    if not sep or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ValueError(f"--http must be HOST:PORT like 127.0.0.1:8088, got {text!r}")
    return host, int(port)


@dataclass
class ServiceConfig:
    db: str = "fleet.sqlite"
    http: str = "127.0.0.1:8088"
    token_file: Path | None = None
    stale_days: float = 180.0
    status_every_s: float = 60.0
    retention_days: float = 30.0
    query_timeout: float = 5.0


def serve(zenoh_config: Any, options: ServiceConfig,
          on_ready: Callable[[str], None] | None = None) -> int:
    """Run until stopped; raises ServiceError when it cannot start."""
    try:
        host, port = parse_http(options.http)
        tokens = actions.load_tokens(options.token_file) if options.token_file else None
        store = Store(options.db, status_every_s=options.status_every_s,
                      retention_days=options.retention_days)
    except ValueError as exc:
        raise ServiceError(str(exc), 2) from None
    except Exception as exc:  # the database driver's own errors: unreachable, refused
        raise ServiceError(f"--db {options.db}: cannot open the database: {exc}", 2) from None
    try:
        session = zenoh.open(zenoh_config)
    except zenoh.ZError as exc:
        store.close()
        raise ServiceError(f"no zenoh: nothing reachable ({str(exc).split(' at /')[0]})",
                           4) from None
    ingest = Ingest(session, store, query_timeout=options.query_timeout)
    try:
        ingest.start()

        def trigger(robot: str, request: dict[str, Any]) -> dict[str, Any] | None:
            return actions.send_trigger(session, robot, request, options.query_timeout)

        def watch(robot: str, limit: int) -> dict[str, Any] | None:
            return watch_windows(session, robot, limit, options.query_timeout)

        app = create_app(store, views.Settings(stale_days=options.stale_days),
                         stats=ingest.stats, tokens=tokens, trigger=trigger, watch=watch)
        config = uvicorn.Config(app, host=host, port=port, log_level="warning",
                                access_log=False, lifespan="off")
        server = uvicorn.Server(config)
        url = f"http://{options.http}/"
        log.info("fleet service: %s, database %s, %s", url, store.url.split("@")[-1],
                 "technician actions enabled" if tokens else "read-only")
        if on_ready is not None:
            on_ready(url)
        # uvicorn catches SIGTERM, shuts down, restores the handler it found and raises the
        # signal again: with the default handler that would kill us before the queued
        # events are written. A no-op handler makes SIGTERM a clean exit 0.
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGTERM, lambda *_: None)
        server.run()
        return 0
    finally:
        ingest.close()
        session.close()
        store.close()
