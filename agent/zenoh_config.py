"""Zenoh session configuration: the robot file's ``[zenoh]`` table, ``ZENOH_CONFIG``, CLI flags.

Precedence for the agent: ``[zenoh] config`` (a JSON5 file) > the table's ``mode``/``listen``/
``connect`` > ``ZENOH_CONFIG`` > the default, a peer listening on ``tcp/127.0.0.1:7447``.
Multicast scouting is off unless ``multicast_scouting = true`` (or a config file turns it on
explicitly); gossip is off for configurations built from keys. The command-line flags
themselves are ``agent.zenoh_args`` (no zenoh import: ``selfcal --help`` stays fast).
"""

from __future__ import annotations

import argparse
import json
import os
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import zenoh

from agent.zenoh_args import DEFAULT_ENDPOINT, DEFAULT_TIMEOUT, ENV

MODES = ("peer", "client", "router")
KEYS = ("mode", "listen", "connect", "config", "multicast_scouting")
_ENDPOINT = re.compile(r"^[a-z][a-z0-9+-]*/\S+$")


def _endpoints(table: Mapping[str, Any], key: str) -> list[str] | None:
    if key not in table:
        return None
    value = table[key]
    if not isinstance(value, list) or not all(
        isinstance(e, str) and _ENDPOINT.match(e) for e in value
    ):
        raise ValueError(
            f"[zenoh] {key} must be a list of endpoints like {DEFAULT_ENDPOINT!r}, got {value!r}"
        )
    return list(value)


def validate_zenoh_table(table: Mapping[str, Any] | None) -> dict[str, Any]:
    """Check a ``[zenoh]`` table; return it normalised (all KEYS present) or raise ValueError.

    Pure: no file is opened. ``config`` becomes a Path (relative paths are the robot-file
    loader's to resolve); ``mode``/``listen``/``connect`` are None when ``config`` is given.
    """
    table = {} if table is None else table
    if not isinstance(table, Mapping):
        raise ValueError("[zenoh] must be a table")
    for key in table:
        if key not in KEYS:
            raise ValueError(f"[zenoh] {key} is not a known key (known: {', '.join(KEYS)})")
    scouting = table.get("multicast_scouting")
    if scouting is not None and not isinstance(scouting, bool):
        raise ValueError(f"[zenoh] multicast_scouting must be true or false, got {scouting!r}")
    if "config" in table:
        config = table["config"]
        if not isinstance(config, str | Path) or not str(config).strip():
            raise ValueError(f"[zenoh] config must be the path of a JSON5 file, got {config!r}")
        clash = [k for k in ("mode", "listen", "connect") if k in table]
        if clash:
            raise ValueError(
                f"[zenoh] {clash[0]} cannot be combined with [zenoh] config: put it in the file"
            )
        return {"mode": None, "listen": None, "connect": None, "config": Path(config),
                "multicast_scouting": scouting}
    mode = table.get("mode", "peer")
    if mode not in MODES:
        raise ValueError(f"[zenoh] mode must be one of {', '.join(MODES)}, got {mode!r}")
    listen = _endpoints(table, "listen")
    connect = _endpoints(table, "connect") or []
    if mode == "client":
        if listen:
            raise ValueError("[zenoh] listen is not allowed in client mode (clients only connect)")
        if not connect:
            raise ValueError("[zenoh] connect must name at least one endpoint in client mode")
        listen = []
    elif listen is None:
        listen = [DEFAULT_ENDPOINT]
    return {"mode": mode, "listen": listen, "connect": connect, "config": None,
            "multicast_scouting": scouting}


def _from_file(path: Path, origin: str):
    if not path.is_file():
        raise ValueError(f"{origin}: zenoh config file not found: {path}")
    try:
        return zenoh.Config.from_file(str(path))
    except Exception as exc:  # zenoh raises its own error type with the parser's message
        raise ValueError(f"{origin}: bad zenoh config file {path}: {exc}") from exc


def _from_keys(mode: str, listen: Sequence[str], connect: Sequence[str]):
    cfg = zenoh.Config()
    cfg.insert_json5("mode", json.dumps(mode))
    cfg.insert_json5("listen/endpoints", json.dumps(list(listen)))
    cfg.insert_json5("connect/endpoints", json.dumps(list(connect)))
    cfg.insert_json5("scouting/gossip/enabled", "false")
    return cfg


def _scouting(cfg, enabled: bool | None) -> None:
    """Set multicast scouting: explicit value, else off unless the file already says."""
    if enabled is None and cfg.get_json("scouting/multicast/enabled") not in ("null", ""):
        return
    cfg.insert_json5("scouting/multicast/enabled", json.dumps(bool(enabled)))


def session_config(table: Mapping[str, Any] | None = None, env: Mapping[str, str] | None = None):
    """The agent's ``zenoh.Config`` from its ``[zenoh]`` table and environment (see module doc)."""
    env = os.environ if env is None else env
    spec = validate_zenoh_table(table)
    if spec["config"] is not None:
        cfg = _from_file(spec["config"], "[zenoh] config")
    elif table and any(k in table for k in ("mode", "listen", "connect")):
        cfg = _from_keys(spec["mode"], spec["listen"], spec["connect"])
    elif env.get(ENV):
        cfg = _from_file(Path(env[ENV]), ENV)
    else:
        cfg = _from_keys(spec["mode"], spec["listen"], spec["connect"])
    _scouting(cfg, spec["multicast_scouting"])
    return cfg


def client_config(
    connect: Sequence[str] | None = None,
    config_file: Path | None = None,
    env: Mapping[str, str] | None = None,
    timeout: float | None = None,
):
    """A command-line tool's ``zenoh.Config``: ``config_file`` > ``ZENOH_CONFIG`` > a client.

    The default is a client connecting to ``connect`` (or ``tcp/127.0.0.1:7447``) that gives
    up after ``timeout`` seconds (default 5); explicit ``connect`` endpoints and ``timeout``
    replace a file's.
    """
    env = os.environ if env is None else env
    for endpoint in connect or ():
        if not _ENDPOINT.match(endpoint):
            raise ValueError(
                f"--connect must be an endpoint like {DEFAULT_ENDPOINT!r}, got {endpoint!r}"
            )
    path = config_file or (Path(env[ENV]) if env.get(ENV) else None)
    if path is not None:
        cfg = _from_file(path, "--config" if config_file else ENV)
        if connect:
            cfg.insert_json5("connect/endpoints", json.dumps(list(connect)))
    else:
        cfg = _from_keys("client", [], list(connect or [DEFAULT_ENDPOINT]))
    if timeout is not None or cfg.get_json("connect/timeout_ms") in ("null", ""):
        seconds = DEFAULT_TIMEOUT if timeout is None else timeout
        cfg.insert_json5("connect/timeout_ms", str(max(1, round(seconds * 1000))))
    _scouting(cfg, None)
    return cfg


def client_config_from_args(args: argparse.Namespace):
    """``client_config`` from the arguments added by ``add_client_arguments``.

    Also sets ``args.timeout`` to its effective value (the answer timeout).
    """
    cfg = client_config(args.connect, args.config, timeout=args.timeout)
    if args.timeout is None:
        args.timeout = DEFAULT_TIMEOUT
    return cfg
