"""The dashboard and the JSON API (Starlette); every asset is served from ``static/``.

Pages: ``/`` (the fleet table) and ``/robots/<id>`` (history and plots), drawn in the
browser from the JSON API: ``/api/robots``, ``/api/robots/<id>``,
``/api/robots/<id>/calibrations`` (``?limit=N``), ``/api/robots/<id>/calibrations.csv``,
``/api/alerts``, ``/api/stats``, ``/api/actions``, ``/api/robots/<id>/watch`` (the robot's
recent drift-watch windows, asked live). ``POST /api/robots/<id>/actions`` sends
a trigger query for a technician whose bearer token is in the token file; without a token
file the service is read-only (403).
"""

from __future__ import annotations

import json
import logging
import re
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any
from urllib.parse import quote

from starlette.applications import Starlette
from starlette.concurrency import run_in_threadpool
from starlette.requests import Request
from starlette.responses import JSONResponse as _StarletteJSON
from starlette.responses import Response
from starlette.routing import Mount, Route
from starlette.staticfiles import StaticFiles
from starlette.templating import Jinja2Templates

from contract.jsonsafe import json_ready
from contract.params import MODELS
from fleet import actions, jsontext, views
from fleet.store import Store

log = logging.getLogger(__name__)
HERE = Path(__file__).resolve().parent
SUMMARY_TTL_S = 1.0  # every open dashboard polls every 2 s: they share one computation
Trigger = Callable[[str, dict[str, Any]], "dict[str, Any] | None"]
Watch = Callable[[str, int], "dict[str, Any] | None"]


def _encode(body: Any) -> bytes:
    """Strict JSON in UTF-8; a lone surrogate (in a row stored before the ingest refused
    them) is sent as its \\u escape, where UTF-8 has no way to write it."""
    text = json.dumps(body, ensure_ascii=False, allow_nan=False, separators=(",", ":"))
    try:
        return text.encode()
    except UnicodeEncodeError:
        return json.dumps(body, allow_nan=False, separators=(",", ":")).encode()


class JSONResponse(_StarletteJSON):
    """Starlette's JSON response, encoded by :func:`_encode`."""

    def render(self, content: Any) -> bytes:
        return _encode(content)


def _error(status: int, reason: str) -> JSONResponse:
    return JSONResponse({"error": reason}, status_code=status)


MAX_COUNT = 10**9  # a count beyond any table: the database's integers hold it


def _count(request: Request, name: str, low: int = 1) -> int | None:
    text = request.query_params.get(name)
    if text is None:
        return None
    if not (text.isascii() and text.isdigit()) or not low <= int(text) <= MAX_COUNT:
        what = "a positive integer" if low else "an integer >= 0"
        raise ValueError(f"{name} must be {what} up to {MAX_COUNT}, got {text!r}")
    return int(text)


def _attachment(name: str) -> str:
    """A content-disposition naming the file ``name``: an ASCII fallback, and the name
    itself encoded as RFC 6266 allows (an HTTP header is latin-1)."""
    fallback = re.sub(r"[^A-Za-z0-9._-]", "_", name)
    return f"attachment; filename=\"{fallback}\"; filename*=UTF-8''{quote(name, safe='')}"


def units() -> dict[str, list[Any]]:
    """``{parameter: [factor, unit]}`` that show each known parameter to a person."""
    return {i.name: list(i.human()) for m in MODELS.values() for i in m.all_parameters()}


def create_app(store: Store, settings: views.Settings, *,
               stats: Callable[[], dict[str, Any]] | None = None,
               tokens: dict[str, str] | None = None,
               trigger: Trigger | None = None, watch: Watch | None = None) -> Starlette:
    """The web application over ``store``; ``trigger(robot, request)`` sends an action,
    ``watch(robot, limit)`` asks a robot for its recent drift-watch windows."""
    templates = Jinja2Templates(directory=str(HERE / "templates"))
    writable = bool(tokens) and trigger is not None
    unit_json = json.dumps(units())
    cache: dict[str, Any] = {"at": -1e9, "robots": None}
    cache_lock = threading.Lock()

    def fleet_view() -> dict[str, Any]:
        """Every robot's summary, and the encoded bodies, computed at most once a TTL."""
        with cache_lock:
            if time.monotonic() - cache["at"] > SUMMARY_TTL_S:
                robots = views.summaries(store, settings)
                alerts = [a for r in robots for a in r["alerts"]]
                cache.update(at=time.monotonic(), robots=_encode({"robots": robots}),
                             alerts=_encode({"alerts": alerts}))
            return cache

    def page(request: Request, name: str, **context: Any) -> Response:
        return templates.TemplateResponse(
            request, name, {"writable": writable, "stale_days": settings.stale_days,
                      "units": unit_json, **context})

    def index(request: Request) -> Response:
        return page(request, "fleet.html")

    def robot_page(request: Request) -> Response:
        robot = request.path_params["robot"]
        if store.robot(robot) is None:
            return page(request, "missing.html", robot=robot)
        return page(request, "robot.html", robot=robot)

    def api_robots(request: Request) -> Response:
        return Response(fleet_view()["robots"], media_type="application/json")

    def api_robot(request: Request) -> Response:
        robot = request.path_params["robot"]
        try:
            history = _count(request, "history", low=0)
        except ValueError as exc:
            return _error(400, str(exc))
        found = views.summary(store, robot, settings,
                              history=500 if history is None else min(history, 20_000))
        return _error(404, f"unknown robot {robot!r}") if found is None else JSONResponse(found)

    def api_calibrations(request: Request) -> Response:
        robot = request.path_params["robot"]
        try:
            limit = _count(request, "limit")
        except ValueError as exc:
            return _error(400, str(exc))
        if store.robot(robot) is None:
            return _error(404, f"unknown robot {robot!r}")
        return JSONResponse({"robot": robot, "entries": store.calibrations(robot, limit)})

    def api_calibrations_csv(request: Request) -> Response:
        robot = request.path_params["robot"]
        if store.robot(robot) is None:
            return _error(404, f"unknown robot {robot!r}")
        return Response(views.calibrations_csv(store.calibrations(robot)),
                        media_type="text/csv",
                        headers={"content-disposition":
                                 _attachment(f"{robot}-calibrations.csv")})

    async def api_watch(request: Request) -> Response:
        robot = request.path_params["robot"]
        try:
            limit = _count(request, "limit") or 50
        except ValueError as exc:
            return _error(400, str(exc))
        if await run_in_threadpool(store.robot, robot) is None:
            return _error(404, f"unknown robot {robot!r}")
        if watch is None:
            return _error(503, "this service asks no robot (no zenoh session)")
        found = await run_in_threadpool(watch, robot, limit)
        if found is None:
            return _error(504, f"no answer from {robot}: not reachable or not authorised")
        return JSONResponse({"robot": robot, **json_ready(found)})

    def api_alerts(request: Request) -> Response:
        return Response(fleet_view()["alerts"], media_type="application/json")

    def api_stats(request: Request) -> Response:
        return JSONResponse({"ingest": stats() if stats else None, "rows": store.counts(),
                             "schema_version": store.version})

    def api_actions(request: Request) -> Response:
        return JSONResponse({"writable": writable, "actions": store.actions()})

    async def post_action(request: Request) -> Response:
        robot = request.path_params["robot"]
        if not writable or trigger is None:
            return _error(403, "read-only: the service runs without --token-file")
        name = actions.who(tokens, request.headers.get("authorization"))
        if name is None:
            return _error(401, "a technician's bearer token is needed")
        if await run_in_threadpool(store.robot, robot) is None:
            return _error(404, f"unknown robot {robot!r}")
        try:
            body, _ = jsontext.loads(await request.body())
            req = actions.trigger_request(body)
        except ValueError as exc:  # NotJson too
            return _error(400, f"bad action: {exc}")
        reply = json_ready(await run_in_threadpool(trigger, robot, req))
        await run_in_threadpool(store.log_action, name, robot, req, reply)
        log.info("action by %s on %s: %s -> %s", name, robot, req, reply)
        if reply is None:
            return _error(504, f"no answer from {robot}: not reachable or not authorised")
        return JSONResponse({"who": name, "robot": robot, "request": req,
                             "reply": reply})

    routes = [
        Route("/", index),
        Route("/robots/{robot}", robot_page),
        Route("/api/robots", api_robots),
        Route("/api/robots/{robot}", api_robot),
        Route("/api/robots/{robot}/calibrations", api_calibrations),
        Route("/api/robots/{robot}/calibrations.csv", api_calibrations_csv),
        Route("/api/robots/{robot}/actions", post_action, methods=["POST"]),
        Route("/api/robots/{robot}/watch", api_watch),
        Route("/api/alerts", api_alerts),
        Route("/api/stats", api_stats),
        Route("/api/actions", api_actions),
        Mount("/static", StaticFiles(directory=str(HERE / "static")), name="static"),
    ]
    return Starlette(routes=routes)
