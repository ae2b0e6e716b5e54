"""The NAV350 session: connect, log in, start up, poll ``mNPOSGetData``, reconnect.

``Nav350Client.scans()`` yields one ``Nav350Scan`` per good answer until ``stop()``. On a
connect failure, reply timeout, closed socket, start-up refusal, repeated ``sFA`` or
"wrong operating mode" it closes, backs off (doubling up to ``backoff_max``) and redoes
the whole start-up. A frame that does not parse, an ``sFA`` or an error code is counted,
logged (rate-limited) and polling goes on. Every wait is bounded and stop-aware: no busy
loop, and ``stop()`` takes effect within a quarter second. Stopping sends standby.
"""

from __future__ import annotations

import contextlib
import errno
import logging
import math
import os
import select
import socket
import threading
import time
from collections import Counter, deque
from collections.abc import Callable, Iterator

import numpy as np

from drivers.nav350.clock import FirstBeamStamper
from drivers.nav350.cola import make_framer
from drivers.nav350.config import Nav350Config
from drivers.nav350.convert import Nav350Scan, ranges_m, reflectors, ros_angle, sensor_pose
from drivers.nav350.telegrams import (
    ERROR_CODES,
    MODE_NAVIGATION,
    MODE_STANDBY,
    SFA_NAMES,
    Channel,
    PoseData,
    Telegram,
    TelegramError,
    build_values,
    parse,
    read_pose_data,
)
from drivers.source import Backoff

log = logging.getLogger("drivers.nav350")

SLICE_S = 0.25  # longest a blocking call runs before the stop flag is looked at
LOST_GRACE_S = 0.5  # after a broken frame, how long to wait for the answer before re-asking
MAX_SFA_IN_A_ROW = 3
ANSWER_OF = {"sMN": "sAN", "sWN": "sWA", "sRN": "sRA"}
QUICKACK: int | None = getattr(socket, "TCP_QUICKACK", None)  # Linux only


class Nav350Error(Exception):
    """A fault that ends the session (the client reconnects)."""

    counter = "link_errors"


class LinkDown(Nav350Error):
    counter = "link_errors"


class ConnectFailed(LinkDown):
    counter = "connect_failures"


class ReplyTimeout(Nav350Error):
    counter = "reply_timeouts"


class StartupError(Nav350Error):
    counter = "startup_failures"


class SopasError(Nav350Error):
    """An ``sFA`` answer; ``code`` and its name."""

    counter = "sfa_errors"

    def __init__(self, code: int, request: str) -> None:
        self.code = code
        self.request = request
        super().__init__(f"{request}: sFA {code:X} ({SFA_NAMES.get(code, 'unknown code')})")


class _Stopped(Exception):
    pass


class _Link:
    """One TCP connection and the frames read from it."""

    def __init__(self, sock: socket.socket, client: Nav350Client) -> None:
        self.sock = sock
        self.c = client
        self.pending: deque[bytes] = deque()
        self.rx_ns = 0  # host time of the read that completed the newest frames
        self._drops = client.framer_drops()

    def send(self, payload: bytes) -> None:
        try:
            self.sock.settimeout(self.c.cfg.reply_timeout)
            self.sock.sendall(self.c.framer.encode(payload))
        except OSError as exc:
            raise LinkDown(f"send failed: {exc}") from exc

    def dropped(self) -> bool:
        """True if the framer dropped a frame since the last call."""
        now = self.c.framer_drops()
        lost, self._drops = now > self._drops, now
        return lost

    def receive(self, deadline: float, interruptible: bool = True) -> bytes:
        while not self.pending:
            if interruptible and self.c.stopping:
                raise _Stopped
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise ReplyTimeout("no answer in time")
            self.sock.settimeout(min(remaining, SLICE_S))
            try:
                data = self.sock.recv(1 << 16)
            except TimeoutError:
                continue
            except OSError as exc:
                raise LinkDown(f"receive failed: {exc}") from exc
            if not data:
                raise LinkDown("connection closed by the sensor")
            self.quickack()
            frames = self.c.framer.feed(data)
            if frames:
                self.rx_ns = self.c.now_ns()
                self.pending.extend(frames)
        return self.pending.popleft()

    def quickack(self) -> None:
        """ACK at once (Linux TCP_QUICKACK, cleared by the kernel: re-armed after each
        receive): a device with Nagle on holds its sAN until its sMA is ACKed (40 ms)."""
        if self.c.quickack and QUICKACK is not None:
            with contextlib.suppress(OSError):
                self.sock.setsockopt(socket.IPPROTO_TCP, QUICKACK, 1)

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self.sock.close()


class Nav350Client:
    """Drive one NAV350 (or the fake) and yield its scans; see the module docstring."""

    def __init__(
        self, cfg: Nav350Config, *, now_ns: Callable[[], int] = time.time_ns, quickack: bool = True
    ) -> None:
        self.cfg = cfg
        self.quickack = quickack  # False: the kernel's delayed ACKs (to show the stall)
        self.now_ns = now_ns
        self.framer = make_framer(cfg.framing, cfg.max_frame_bytes)
        self.stamper: FirstBeamStamper[tuple[PoseData, Channel, int]] = FirstBeamStamper(
            cfg.scan_period
        )
        self.clock = self.stamper.clock
        self.state = "idle"
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._counts: Counter[str] = Counter()
        self._last_stamp: int | None = None
        self._last_log: dict[str, float] = {}

    # ------------------------------------------------------------------ public

    @property
    def stopping(self) -> bool:
        return self._stop.is_set()

    def stop(self) -> None:
        """Ask ``scans()`` to end (standby, close); safe from any thread."""
        self._stop.set()

    def stats(self) -> dict[str, int]:
        fs = self.framer.stats
        with self._lock:
            out = dict(self._counts)
        out.update(
            frames=fs.frames,
            garbage_bytes=fs.garbage_bytes,
            truncated_frames=fs.truncated,
            oversized_frames=fs.oversized,
            bad_checksums=fs.bad_checksum,
        )
        return out

    def scans(self) -> Iterator[Nav350Scan]:
        """Scans as they come, across reconnects, until ``stop()``."""
        backoff = Backoff(self.cfg.backoff_initial, self.cfg.backoff_max)
        failures = 0
        while not self.stopping:
            link = None
            wait = 0.0
            try:
                self.state = "connecting"
                link = self._connect()
                self.state = "starting"
                self._startup(link)
                self._count("connects")
                if failures:
                    self._count("reconnects")
                    log.warning("NAV350 %s: back after %d failed attempts", self._addr, failures)
                failures = 0
                backoff.up()
                self.state = "polling"
                yield from self._poll(link)
            except _Stopped:
                pass
            except Nav350Error as exc:
                failures += 1
                wait = backoff.failed()
                self._count(exc.counter)
                self._warn("session", f"NAV350 {self._addr}: {exc}; retry in {wait:.2f} s")
            finally:
                if link is not None:
                    self._close(link, clean=self.stopping)
            if self.stopping:
                break
            self.state = "backoff"
            self._stop.wait(wait or backoff.failed())
        self.state = "stopped"

    # ------------------------------------------------------------------ internals

    @property
    def _addr(self) -> str:
        return f"{self.cfg.host}:{self.cfg.port}"

    def _count(self, key: str, n: int = 1) -> None:
        with self._lock:
            self._counts[key] += n

    def _warn(self, key: str, msg: str) -> None:
        """Log at WARNING at most every 5 s per kind of event, else at DEBUG."""
        now = time.monotonic()
        if now - self._last_log.get(key, -math.inf) >= 5.0:
            self._last_log[key] = now
            log.warning(msg)
        else:
            log.debug(msg)

    def framer_drops(self) -> int:
        fs = self.framer.stats
        return fs.truncated + fs.oversized + fs.bad_checksum

    def _connect(self) -> _Link:
        """A non-blocking connect, so that stop() is seen while the sensor is unreachable."""
        cfg = self.cfg
        try:
            family, kind, proto, _, addr = socket.getaddrinfo(
                cfg.host, cfg.port, type=socket.SOCK_STREAM
            )[0]
        except (OSError, UnicodeError) as exc:
            raise ConnectFailed(f"cannot resolve {cfg.host!r}: {exc}") from exc
        sock = socket.socket(family, kind, proto)
        try:
            sock.setblocking(False)
            err = sock.connect_ex(addr)
            deadline = time.monotonic() + cfg.connect_timeout
            while err in (errno.EINPROGRESS, errno.EALREADY, errno.EAGAIN):
                if self.stopping:
                    raise _Stopped
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise ConnectFailed(f"connect to {self._addr} timed out")
                _, writable, _ = select.select([], [sock], [], min(remaining, SLICE_S))
                if writable:
                    err = sock.getsockopt(socket.SOL_SOCKET, socket.SO_ERROR)
            if err:
                raise ConnectFailed(f"connect to {self._addr} failed: {os.strerror(err)}")
            sock.setblocking(True)
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        except OSError as exc:
            sock.close()
            raise ConnectFailed(f"connect to {self._addr} failed: {exc}") from exc
        except BaseException:
            sock.close()
            raise
        self.framer.reset()
        dropped = self.stamper.reset()
        if dropped:
            self._count("unstamped_dropped", dropped)  # the session ended before they settled
        link = _Link(sock, self)
        link.quickack()
        return link

    def _close(self, link: _Link, clean: bool) -> None:
        if clean:
            try:
                self._request(
                    link, "sMN", "mNEVAChangeState", MODE_STANDBY, timeout=1.0, interruptible=False
                )
            except (Nav350Error, _Stopped) as exc:
                log.debug("NAV350 standby at stop failed: %s", exc)
        link.close()

    def _request(
        self,
        link: _Link,
        kind: str,
        name: str,
        *values: int,
        timeout: float,
        interruptible: bool = True,
    ) -> tuple[int, ...]:
        """Send a fixed-layout request and return the fields of its answer."""
        link.send(build_values(self.cfg.framing, kind, name, *values))
        deadline = time.monotonic() + timeout
        answer = ANSWER_OF[kind]
        while True:
            try:
                payload = link.receive(deadline, interruptible)
            except ReplyTimeout:
                raise ReplyTimeout(f"no answer to {kind} {name} in {timeout:.1f} s") from None
            tel = self._parse(payload)
            if tel is None:
                continue
            if tel.kind == "sFA":
                raise SopasError(tel.sfa_code or 0, f"{kind} {name}")
            if tel.name == name and tel.kind == answer:
                try:
                    return tel.values()
                except TelegramError as exc:
                    raise StartupError(f"bad answer to {kind} {name}: {exc}") from exc
            if tel.name == "mNPOSGetData":
                self._count("stale_answers")  # the answer to a poll we stopped waiting for
            elif not (tel.kind == "sMA" and tel.name == name):
                self._count("unexpected")

    def _parse(self, payload: bytes) -> Telegram | None:
        try:
            return parse(payload, self.cfg.framing)
        except TelegramError as exc:
            self._count("parse_errors")
            self._warn("parse", f"NAV350: dropped a frame that does not parse: {exc}")
            return None

    def _startup(self, link: _Link) -> None:
        cfg = self.cfg
        t = cfg.startup_timeout
        (ok,) = self._request(
            link, "sMN", "SetAccessMode", cfg.access_level, cfg.password, timeout=t
        )
        if ok != 1:
            raise StartupError(
                f"SetAccessMode {cfg.access_level} refused: check access_level and password"
            )
        self._change_state(link, MODE_STANDBY)
        self._request(link, "sWN", "NEVACurrLayer", cfg.layer, timeout=t)
        self._request(link, "sWN", "NLMDLandmarkDataFormat", 0, 1, 1, timeout=t)
        self._request(link, "sWN", "NAVScanDataFormat", 1, 1, timeout=t)
        self._request(link, "sWN", "NPOSPoseDataFormat", 1, 1, timeout=t)
        self._change_state(link, MODE_NAVIGATION)

    def _change_state(self, link: _Link, mode: int) -> None:
        err, new = self._request(
            link, "sMN", "mNEVAChangeState", mode, timeout=self.cfg.startup_timeout
        )
        if err != 0 or new != mode:
            raise StartupError(
                f"mNEVAChangeState {mode}: error {err} ({ERROR_CODES.get(err, '?')}), mode {new}"
            )

    def _poll(self, link: _Link) -> Iterator[Nav350Scan]:
        cfg = self.cfg
        request = build_values(cfg.framing, "sMN", "mNPOSGetData", 1, 2)
        sfa_in_a_row = 0
        while not self.stopping:
            sent = time.monotonic()
            link.send(request)
            self._count("requests")
            tel = self._await_data(link, sent + cfg.reply_timeout)
            if isinstance(tel, SopasError):
                self._count(f"sfa_{tel.code:X}")
                self._warn("sfa", f"NAV350: {tel}")
                sfa_in_a_row += 1
                if sfa_in_a_row >= MAX_SFA_IN_A_ROW:
                    raise StartupError(f"{sfa_in_a_row} sFA answers in a row; starting over")
            elif tel is not None:
                sfa_in_a_row = 0
                yield from self._scans_of(tel, link.rx_ns)
            self._pace(sent)

    def _await_data(self, link: _Link, deadline: float) -> Telegram | SopasError | None:
        """The ``sAN mNPOSGetData``; None if its frame was lost (after a short grace)."""
        lost = False
        while True:
            try:
                payload = link.receive(deadline)
            except ReplyTimeout:
                if lost:
                    self._count("lost_answers")
                    return None
                raise ReplyTimeout(
                    f"no answer to mNPOSGetData in {self.cfg.reply_timeout:.1f} s"
                ) from None
            tel = self._parse(payload)
            if tel is None or link.dropped():
                if not lost:
                    lost = True
                    deadline = min(deadline, time.monotonic() + LOST_GRACE_S)
                if tel is None:
                    continue
            if tel.kind == "sFA":
                return SopasError(tel.sfa_code or 0, "sMN mNPOSGetData")
            if tel.name == "mNPOSGetData":
                if tel.kind == "sAN":
                    return tel
                if tel.kind == "sMA":
                    continue
            self._count("unexpected")

    def _pace(self, sent: float) -> None:
        """Never ask more often than twice the scan rate, whatever the device answers."""
        wait = sent + 0.5 * self.cfg.scan_period - time.monotonic()
        if wait > 0 and self._stop.wait(wait):
            raise _Stopped

    def _scans_of(self, tel: Telegram, host_ns: int) -> list[Nav350Scan]:
        """The scans an answer received at ``host_ns`` releases (unusable ones are counted).

        Usually its own; none while the clock has not settled (the first answer of a
        session), then those held with it, stamped by the settled clock.
        """
        try:
            data = read_pose_data(tel)
        except TelegramError as exc:
            self._count("parse_errors")
            self._warn("parse", f"NAV350: dropped an mNPOSGetData answer: {exc}")
            return []
        self._count("answers")
        code = data.error_code
        if code == 1:
            raise StartupError("mNPOSGetData: wrong operating mode; starting over")
        if code not in (0, 4):
            self._count(f"error_code_{code}")
            self._warn("code", f"NAV350: mNPOSGetData error {code} ({ERROR_CODES.get(code, '?')})")
            return []
        if code == 4:
            self._count("no_pose")
        dist = data.channel("DIST1")
        if dist is None or not len(dist.values):
            self._count("no_scan")
            return []
        # The first beam's host time: the clock is fed the end of the sweep (see clock.py).
        released = self.stamper.add((data, dist, host_ns), dist.timestamp_ms, host_ns)
        if released is None:
            self._count("backwards_dropped")
            return []
        out = []
        for (held, held_dist, received_ns), stamp in released:
            scan = self._stamped(held, held_dist, stamp, received_ns)
            if scan is not None:
                out.append(scan)
        return out

    def _stamped(
        self, data: PoseData, dist: Channel, stamp: int, host_ns: int
    ) -> Nav350Scan | None:
        """The scan of an answer received at ``host_ns`` whose first beam is at ``stamp``."""
        period = self.cfg.scan_period
        if self._last_stamp is not None and stamp <= self._last_stamp:
            self._count("backwards_dropped")
            return None
        self._last_stamp = stamp
        self._count("scans")
        pose_stamp = stamp
        if data.pose is not None and data.pose.opt is not None:
            pose_stamp = self.clock.to_host_ns(data.pose.opt.timestamp_ms)
        res = dist.angle_res_mdeg
        intensities = None
        rem = data.remission
        if rem is not None and len(rem.values) == len(dist.values):
            intensities = rem.values.astype(np.float32) * np.float32(rem.scale) + np.float32(
                rem.offset
            )
        return Nav350Scan(
            stamp_ns=stamp,
            host_ns=host_ns,
            sensor_ms=dist.timestamp_ms,
            ranges=ranges_m(dist),
            angle_min=ros_angle(dist.start_angle_mdeg),
            angle_increment=math.radians(res / 1000.0),
            time_increment=period * res / 360000.0,
            scan_time=period,
            intensities=intensities,
            pose=sensor_pose(data, pose_stamp),
            reflectors=reflectors(data),
            error_code=data.error_code,
        )
