"""Open and close a python-can bus from the ``[can]`` Bus arguments, with clear errors."""

from __future__ import annotations

import logging
import socket
from typing import Any

import can

log = logging.getLogger(__name__)

BUS_ERRORS = (can.CanError, OSError, TypeError, ValueError, ImportError)


class BusOpenError(RuntimeError):
    """The bus could not be opened; the message names interface and channel."""


def describe(args: dict[str, Any]) -> str:
    text = f"interface {args.get('interface')!r} channel {args.get('channel')!r}"
    if "host" in args or "port" in args:
        text += f" at {args.get('host')}:{args.get('port')}"
    return text


def _check_reachable(args: dict[str, Any]) -> None:
    """Fail at once where python-can's socketcand client would retry for 10 s in a spin."""
    host, port = args.get("host"), args.get("port")
    if not isinstance(host, str) or isinstance(port, bool) or not isinstance(port, int):
        raise BusOpenError(f"{describe(args)}: socketcand needs host (string) and port (integer)")
    try:
        socket.create_connection((host, port), timeout=1.0).close()
    except OSError as exc:
        raise BusOpenError(f"cannot reach socketcand server {host}:{port}: {exc}") from None


def open_bus(args: dict[str, Any]) -> can.BusABC:
    """A python-can bus for ``args``; BusOpenError on any failure to open it."""
    if args.get("interface") == "socketcand":
        _check_reachable(args)
    try:
        return can.Bus(**args)
    except BUS_ERRORS as exc:
        raise BusOpenError(f"cannot open CAN bus ({describe(args)}): {exc}") from None


def close_bus(bus: can.BusABC) -> None:
    """Shut a bus down; errors while closing are logged, not raised."""
    try:
        bus.shutdown()
    except (can.CanError, OSError) as exc:
        log.warning("closing CAN bus %s: %s", bus.channel_info, exc)
