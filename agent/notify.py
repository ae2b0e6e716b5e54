"""sd_notify client: readiness, status, watchdog and stopping datagrams to systemd.

systemd passes ``$NOTIFY_SOCKET`` (a path, or ``@name`` for the abstract namespace) to a
``Type=notify`` service; the service sends newline-separated ``KEY=VALUE`` datagrams over
AF_UNIX/SOCK_DGRAM. Without the variable every call is a no-op, and a failed send is
logged once and never raised: systemd integration must not take the agent down.
"""

from __future__ import annotations

import logging
import os
import socket
import time
from collections.abc import Callable, Mapping

log = logging.getLogger(__name__)

ENV_SOCKET = "NOTIFY_SOCKET"
ENV_WATCHDOG_USEC = "WATCHDOG_USEC"
ENV_WATCHDOG_PID = "WATCHDOG_PID"


def _socket_address(value: str) -> str | bytes | None:
    """The sendto() address of a ``$NOTIFY_SOCKET`` value, or None if unsupported."""
    if value.startswith("/"):
        return value
    if value.startswith("@") and len(value) > 1:
        return b"\0" + value[1:].encode()
    return None


class Notifier:
    """Sends sd_notify messages to ``$NOTIFY_SOCKET`` (or to ``address`` when given).

    ``unset_environment=True`` removes the notify and watchdog variables from
    ``os.environ`` so child processes (the calibration worker) do not inherit them.
    """

    def __init__(self, address: str | None = None, *, unset_environment: bool = False) -> None:
        raw = os.environ.get(ENV_SOCKET) if address is None else address
        self._address = _socket_address(raw) if raw else None
        self._sock: socket.socket | None = None
        self._warned = False
        if raw and self._address is None:
            self._warn(f"unsupported {ENV_SOCKET}={raw!r}, not notifying systemd")
        if unset_environment:
            for name in (ENV_SOCKET, ENV_WATCHDOG_USEC, ENV_WATCHDOG_PID):
                os.environ.pop(name, None)

    @property
    def enabled(self) -> bool:
        """True when there is a socket to notify."""
        return self._address is not None

    def notify(self, *assignments: str) -> bool:
        """Send ``KEY=VALUE`` lines as one datagram; True if it was sent."""
        if self._address is None:
            return False
        try:
            if self._sock is None:
                self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
            self._sock.sendto("\n".join(assignments).encode(), self._address)
        except OSError as exc:
            self._warn(f"sd_notify to {os.environ.get(ENV_SOCKET, self._address)!r} failed: {exc}")
            return False
        return True

    def ready(self) -> bool:
        """Startup finished: ``READY=1``."""
        return self.notify("READY=1")

    def status(self, text: str) -> bool:
        """One-line human status shown by ``systemctl status``: ``STATUS=text``."""
        return self.notify("STATUS=" + " ".join(text.splitlines()))

    def watchdog(self) -> bool:
        """Keep-alive ping: ``WATCHDOG=1``."""
        return self.notify("WATCHDOG=1")

    def stopping(self) -> bool:
        """Shutdown begun: ``STOPPING=1``."""
        return self.notify("STOPPING=1")

    def close(self) -> None:
        """Close the socket (a later message reopens it)."""
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def _warn(self, message: str) -> None:
        if self._warned:
            log.debug(message)
        else:
            self._warned = True
            log.warning(message)


def watchdog_interval(environ: Mapping[str, str] | None = None) -> float | None:
    """Seconds between watchdog pings (half of ``$WATCHDOG_USEC``), or None if not armed.

    None also when ``$WATCHDOG_PID`` is set and is not this process, or a value is invalid.
    """
    env = os.environ if environ is None else environ
    usec = env.get(ENV_WATCHDOG_USEC)
    if not usec:
        return None
    pid = env.get(ENV_WATCHDOG_PID)
    try:
        if pid and int(pid) != os.getpid():
            return None
        value = int(usec)
    except ValueError:
        log.warning("ignoring invalid WATCHDOG_USEC=%r / WATCHDOG_PID=%r", usec, pid)
        return None
    return value / 2e6 if value > 0 else None


class Watchdog:
    """Pings the systemd watchdog from the daemon's loop, only while it is healthy.

    Call ``maybe_ping(healthy)`` every loop iteration (the loop must turn faster than
    ``interval``); it sends ``WATCHDOG=1`` when ``interval`` seconds have passed since the
    last ping. While unhealthy it sends nothing, so systemd restarts a stuck agent.
    """

    def __init__(
        self,
        notifier: Notifier,
        interval: float | None = None,
        *,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.notifier = notifier
        self.interval = watchdog_interval() if interval is None else interval
        self._clock = clock
        self._last: float | None = None
        self._healthy = True

    @property
    def enabled(self) -> bool:
        """True when systemd armed a watchdog and there is a socket to ping."""
        return self.interval is not None and self.notifier.enabled

    def maybe_ping(self, healthy: bool) -> bool:
        """Ping if healthy and due; True if a ping was sent."""
        if healthy != self._healthy:
            self._healthy = healthy
            if self.enabled:
                log.log(
                    logging.INFO if healthy else logging.WARNING,
                    "watchdog pings %s",
                    "resumed" if healthy else "withheld: agent unhealthy",
                )
        interval = self.interval
        if not healthy or interval is None or not self.notifier.enabled:
            return False
        now = self._clock()
        if self._last is not None and now - self._last < interval:
            return False
        if self.notifier.watchdog():
            self._last = now
            return True
        return False

    def seconds_until_due(self) -> float | None:
        """Seconds until the next ping is due (0 if overdue), None if disabled.

        The daemon may cap its loop's sleep with it.
        """
        if self.interval is None or not self.notifier.enabled:
            return None
        if self._last is None:
            return 0.0
        return max(0.0, self._last + self.interval - self._clock())
