"""A small socketcand-protocol server on 127.0.0.1: a CAN bus over real TCP sockets.

Speaks what python-can's ``socketcand`` interface needs: ``< hi >``, ``< open CH >``,
``< rawmode >``, then ``< frame ID SEC.USEC HEX >`` to clients and ``< send ID DLC B.. >``
from them. A frame one client sends reaches every other client in raw mode, as on a bus;
``send`` puts a frame on the bus from inside the process (the fake robot), ``send_text``
any line (tests use it for garbage and error frames). Loopback addresses only.
"""

from __future__ import annotations

import contextlib
import logging
import re
import selectors
import socket
import threading
import time
from dataclasses import dataclass, field

import can

log = logging.getLogger(__name__)

LOOPBACK = ("127.0.0.1", "localhost")
READY_DELAY = 0.05  # s after "< ok >" to rawmode before frames flow (the client reads the
# ok with one recv; a frame in the same segment would fail its handshake)


@dataclass
class _Client:
    sock: socket.socket
    peer: str
    state: str = "greeted"  # greeted -> open -> raw
    buffer: str = ""
    ready_at: float = field(default=float("inf"))


_HEX = re.compile(r"[0-9A-Fa-f]{1,8}")  # an identifier or dlc: no sign, no 0x, no _
_BYTE = re.compile(r"[0-9A-Fa-f]{1,2}")

def frame_line(msg: can.Message, stamp: float | None = None) -> str:
    """A ``< frame ... >`` line of ``msg``, stamped ``stamp`` s (default: the message's)."""
    ts = msg.timestamp if stamp is None else stamp
    can_id = f"{msg.arbitration_id:08X}" if msg.is_extended_id else f"{msg.arbitration_id:03X}"
    if msg.is_error_frame:
        return f"< error {can_id} {ts:.6f} >"
    return f"< frame {can_id} {ts:.6f} {bytes(msg.data).hex().upper()} >"


def parse_send(text: str) -> can.Message:
    """The frame of a ``send ID DLC B0 B1 ...`` command (inside the brackets)."""
    parts = text.split()
    if len(parts) < 3 or parts[0] != "send":
        raise ValueError(f"not a send command: {text!r}")
    if not all(_HEX.fullmatch(t) for t in parts[1:3]):
        raise ValueError(f"send: identifier and dlc must be hex digits, got {parts[1:3]}")
    bad = [b for b in parts[3:] if not _BYTE.fullmatch(b)]
    if bad:
        raise ValueError(f"send: data bytes must be 1-2 hex digits, got {bad}")
    can_id, dlc = int(parts[1], 16), int(parts[2], 16)
    data = bytes(int(b, 16) for b in parts[3:])
    if not 0 <= dlc <= 8 or len(data) != dlc:
        raise ValueError(f"send: dlc {dlc} but {len(data)} data bytes")
    extended = len(parts[1]) > 3
    if can_id > (0x1FFFFFFF if extended else 0x7FF):
        raise ValueError(f"send: identifier {parts[1]} out of range")
    return can.Message(arbitration_id=can_id, is_extended_id=extended, data=data)


class SocketcandServer:
    """Serve one CAN channel to socketcand clients on ``host:port`` (0: a free port)."""

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = 0,
        channel: str = "can0",
        keep_stamps: bool = False,
    ) -> None:
        if host not in LOOPBACK:
            raise ValueError(f"the fake socketcand server listens on loopback only, not {host}")
        self.host, self.channel, self.keep_stamps = "127.0.0.1", channel, keep_stamps
        self._listen = socket.create_server((self.host, port))
        self.port: int = self._listen.getsockname()[1]
        self._sel = selectors.DefaultSelector()
        self._wake_r, self._wake_w = socket.socketpair()
        self._clients: dict[int, _Client] = {}
        self._lock = threading.Lock()
        self._raw_client = threading.Condition(self._lock)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.counts = {"clients": 0, "frames_out": 0, "frames_in": 0, "bad_commands": 0}

    # ---------------------------------------------------------------- control

    def start(self) -> SocketcandServer:
        self._sel.register(self._listen, selectors.EVENT_READ)
        self._sel.register(self._wake_r, selectors.EVENT_READ)
        self._thread = threading.Thread(target=self._run, name="socketcand-fake", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        with self._lock:
            self._raw_client.notify_all()
        with contextlib.suppress(OSError):
            self._wake_w.send(b"x")
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        with self._lock:
            for c in list(self._clients.values()):
                c.sock.close()
            self._clients.clear()
        for s in (self._listen, self._wake_r, self._wake_w):
            s.close()
        self._sel.close()

    def __enter__(self) -> SocketcandServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def wait_for_client(self, timeout: float | None = None) -> bool:
        """Wait until a client is in raw mode and ready for frames."""
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._lock:
            while True:
                ready = [c.ready_at for c in self._clients.values() if c.state == "raw"]
                now = time.monotonic()
                if ready:
                    wait = min(ready) - now
                    if wait <= 0:
                        return True
                else:
                    wait = None
                if deadline is not None:
                    left = deadline - now
                    if left <= 0:
                        return False
                    wait = left if wait is None else min(wait, left)
                self._raw_client.wait(wait)
                if self._stop.is_set():
                    return False

    # ---------------------------------------------------------------- the bus

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Put ``msg`` on the bus: every ready raw-mode client receives it."""
        stamp = msg.timestamp if self.keep_stamps else time.time()
        self._broadcast(frame_line(msg, stamp), exclude=None)

    def send_text(self, text: str) -> None:
        """Send any text to the ready raw-mode clients (for fault injection)."""
        self._broadcast(text, exclude=None, count=False)

    def error_frame(self, error_class: int) -> None:
        """An error frame of SocketCAN class ``error_class`` (0x40: bus-off)."""
        msg = can.Message(arbitration_id=error_class, is_error_frame=True, is_extended_id=True)
        self.send(msg)

    def _broadcast(self, text: str, exclude: int | None, count: bool = True) -> None:
        payload = text.encode("ascii")
        now = time.monotonic()
        with self._lock:
            for fd, c in self._clients.items():
                if fd == exclude or c.state != "raw" or now < c.ready_at:
                    continue
                try:
                    c.sock.sendall(payload)
                    if count:
                        self.counts["frames_out"] += 1
                except OSError:  # the server thread sees the shut socket and drops it
                    c.state = "dead"
                    with contextlib.suppress(OSError):
                        c.sock.shutdown(socket.SHUT_RDWR)

    # ---------------------------------------------------------------- server thread

    def _run(self) -> None:
        while not self._stop.is_set():
            for key, _ in self._sel.select(timeout=1.0):
                sock = key.fileobj
                if sock is self._wake_r:
                    continue
                if sock is self._listen:
                    self._accept()
                else:
                    self._serve(sock)  # type: ignore[arg-type]

    def _accept(self) -> None:
        try:
            sock, peer = self._listen.accept()
        except OSError:
            return
        sock.settimeout(1.0)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)  # one frame, one segment
        with self._lock:
            self._clients[sock.fileno()] = _Client(sock, f"{peer[0]}:{peer[1]}")
            self.counts["clients"] += 1
        self._sel.register(sock, selectors.EVENT_READ)
        self._reply(sock, "< hi >")

    def _reply(self, sock: socket.socket, text: str) -> None:
        try:
            with self._lock:
                sock.sendall(text.encode("ascii"))
        except OSError:
            pass  # a dead client reads as closed on the next select

    def _drop(self, fd: int) -> None:
        with self._lock:
            c = self._clients.pop(fd, None)
        if c is not None:
            with contextlib.suppress(KeyError, ValueError):
                self._sel.unregister(c.sock)
            c.sock.close()

    def _serve(self, sock: socket.socket) -> None:
        fd = sock.fileno()
        try:
            data = sock.recv(4096)
        except OSError:
            data = b""
        c = self._clients.get(fd)
        if not data or c is None:
            self._drop(fd)
            return
        c.buffer += data.decode("ascii", errors="replace")
        while True:
            start, end = c.buffer.find("<"), c.buffer.find(">")
            if start == -1 or end == -1:
                if len(c.buffer) > 4096:
                    c.buffer = ""
                return
            command = c.buffer[start + 1 : end].strip()
            c.buffer = c.buffer[end + 1 :]
            self._command(c, command)

    def _command(self, c: _Client, command: str) -> None:
        word = command.split(" ", 1)[0]
        if c.state == "greeted" and word == "open":
            if command.split()[1:] == [self.channel]:
                c.state = "open"
                self._reply(c.sock, "< ok >")
            else:
                self._reply(c.sock, "< error could not open bus >")
        elif c.state == "open" and word == "rawmode":
            self._reply(c.sock, "< ok >")
            with self._lock:
                c.state, c.ready_at = "raw", time.monotonic() + READY_DELAY
                self._raw_client.notify_all()
        elif word == "echo":
            self._reply(c.sock, "< echo >")
        elif c.state == "raw" and word == "send":
            try:
                msg = parse_send(command)
            except ValueError as exc:
                self.counts["bad_commands"] += 1
                log.warning("socketcand fake: client %s: %s", c.peer, exc)
                return
            self.counts["frames_in"] += 1
            self._broadcast(frame_line(msg, time.time()), exclude=c.sock.fileno())
        else:
            self.counts["bad_commands"] += 1
            log.warning("socketcand fake: client %s: unexpected %r", c.peer, command)
