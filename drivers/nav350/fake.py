"""A fake NAV350: a TCP server speaking the real protocol (CoLa-A or CoLa-B) on loopback.

It implements the start-up telegrams, refuses what a real device refuses (methods before
login: ``sFA 1``; writes before login: ``sFA A``; polling outside navigation mode:
``errorCode 1``; unknown names: ``sFA 2`` / ``sFA 3``) and answers ``mNPOSGetData`` from a
``ScanFeed`` on a ``Schedule`` of revolutions (its own 8 Hz one by default, or one a
virtual robot plays from a log) and its own millisecond clock (settable start, so the
uint32 wrap can be reached, and drift). As the real device, a poll is answered with the
last COMPLETED revolution (its sweep ended and its pose was computed, ``processing_s``):
``wait = 1`` answers at once when that revolution is newer than the last one this client
got, else when the next one completes; ``wait = 0`` answers at once. ``timestampStart`` is
the sensor clock at the revolution's first beam, so an answer leaves at least one scan
period after it, plus the poll's phase. ``nagle``: Nagle on, the sMA and sAN apart (the
sAN waits for the sMA's ACK); ``refuse_navigation``. ``faults`` injects faults into the next
answers: drop the connection, delay, garbage, a frame in pieces, frames in one send,
error codes, ``sFA``, an oversized frame, a corrupt body, a timestamp going backwards.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import socket
import threading
import time
from collections import Counter, deque
from dataclasses import dataclass, field
from typing import Any

from drivers.nav350.cola import DEFAULT_MAX_FRAME, make_framer
from drivers.nav350.defaults import PASSWORDS
from drivers.nav350.scanfeed import FakeScan, ScanFeed
from drivers.nav350.schedule import WRAP, PeriodicSchedule, Schedule
from drivers.nav350.telegrams import (
    FIELDS,
    MODE_NAVIGATION,
    MODE_STANDBY,
    Channel,
    Pose,
    PoseData,
    PoseOpt,
    Reflector,
    ReflectorOpt,
    Telegram,
    TelegramError,
    build,
    build_sfa,
    build_values,
    parse,
    write_pose_data,
)

log = logging.getLogger("drivers.nav350.fake")

FAULT_KINDS = (
    "drop",  # close the connection instead of answering
    "delay",  # seconds=...: answer that much later
    "garbage",  # data=...: bytes sent before the answer
    "split",  # pieces=..., pause=...: the answer frame in pieces
    "coalesce",  # sMA and sAN in one send
    "error",  # code=...: errorCode in the answer (4: scan blocks still follow)
    "sfa",  # code=...: sFA instead of the answer
    "oversize",  # size=...: an oversized frame before the answer
    "corrupt",  # the answer with its body cut short
    "backwards",  # ms=...: the answer's timestamps that much in the past
)  # any fault also takes instant=True: answer at once instead of at the end of the scan
SLICE_S = 0.25
__all__ = ["WRAP", "FakeNav350", "Faults", "PeriodicSchedule", "Schedule"]


@dataclass
class Fault:
    kind: str
    params: dict[str, Any] = field(default_factory=dict)


class Faults:
    """Faults for the next ``mNPOSGetData`` answers: one fault per answer, in order."""

    def __init__(self) -> None:
        self._queue: deque[Fault] = deque()
        self._lock = threading.Lock()
        self.applied: Counter[str] = Counter()

    def add(self, kind: str, count: int = 1, **params: Any) -> None:
        if kind not in FAULT_KINDS:
            raise ValueError(f"unknown fault {kind!r}; known: {list(FAULT_KINDS)}")
        with self._lock:
            self._queue.extend(Fault(kind, dict(params)) for _ in range(count))

    def pop(self) -> Fault | None:
        with self._lock:
            if not self._queue:
                return None
            fault = self._queue.popleft()
            self.applied[fault.kind] += 1
            return fault

    def pending(self) -> int:
        with self._lock:
            return len(self._queue)


@dataclass
class _Device:
    """State that outlives a connection: mode and data formats."""

    mode: int = MODE_STANDBY
    layer: int = 0
    formats: dict[str, tuple[int, ...]] = field(
        default_factory=lambda: {
            "NEVACurrLayer": (0,),
            "NLMDLandmarkDataFormat": (0, 1, 1),
            "NAVScanDataFormat": (1, 1),
            "NPOSPoseDataFormat": (1, 1),
        }
    )


class _Closed(Exception):
    pass


class FakeNav350:
    """The fake sensor; ``start()`` binds (port 0 = any free one), ``stop()`` closes all."""

    def __init__(
        self,
        feed: ScanFeed,
        *,
        host: str = "127.0.0.1",
        port: int = 0,
        framing: str = "cola-a",
        rate_hz: float = 8.0,
        clock_start_ms: int = 0,
        clock_drift_ppm: float = 0.0,
        processing_s: float = 0.002,
        max_frame: int = DEFAULT_MAX_FRAME,
        schedule: Schedule | None = None,
        nagle: bool = False,
        refuse_navigation: bool = False,
    ) -> None:
        make_framer(framing)  # validates the name
        self.nagle = nagle  # Nagle on, sMA and sAN apart: the sAN waits for the sMA's ACK
        self.refuse_navigation = refuse_navigation  # navigation mode refused (error 3)
        self.feed = feed
        self.host = host
        self.port = port
        self.framing = framing
        self.rate_hz = rate_hz
        self.period = 1.0 / rate_hz
        self.clock_start_ms = clock_start_ms
        self.rate = 1.0 + clock_drift_ppm * 1e-6  # sensor seconds per host second
        self.processing_s = processing_s
        self.max_frame = max_frame
        self.faults = Faults()
        self.device = _Device()
        self.stats: Counter[str] = Counter()
        self.served: deque[tuple[int, int, int]] = deque(maxlen=100_000)  # k, ms, wall ns
        self.sent: deque[tuple[int, int]] = deque(maxlen=100_000)  # ms, wall ns of the sAN
        self._t0 = time.monotonic()
        self._wall_minus_mono_ns = _wall_minus_mono_ns()  # one clock for the served stamps
        self.schedule: Schedule = schedule or PeriodicSchedule(
            self._t0, self.period, clock_start_ms, clock_drift_ppm
        )
        self._stop = threading.Event()
        self._listener: socket.socket | None = None
        self._threads: list[threading.Thread] = []
        self._conns: set[socket.socket] = set()
        self._lock = threading.Lock()

    # ------------------------------------------------------------------ server

    def start(self) -> FakeNav350:
        self._stop.clear()
        lst = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        lst.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            lst.bind((self.host, self.port))
            lst.listen(4)
        except OSError:
            lst.close()
            raise
        lst.settimeout(SLICE_S)
        self.port = lst.getsockname()[1]
        self._listener = lst
        self._spawn(self._accept_loop, "fake-nav350-accept")
        return self

    def stop(self) -> None:
        """Close the listener and every connection; join the threads."""
        self._stop.set()
        if self._listener is not None:
            self._listener.close()
            self._listener = None
        self.drop_connections()
        for t in self._threads:
            if t is not threading.current_thread():
                t.join(timeout=5.0)
        self._threads = [t for t in self._threads if t.is_alive()]

    def drop_connections(self) -> None:
        with self._lock:
            conns = list(self._conns)
        for c in conns:
            with contextlib.suppress(OSError):
                c.shutdown(socket.SHUT_RDWR)

    def __enter__(self) -> FakeNav350:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _spawn(self, target: Any, name: str, *args: Any) -> None:
        t = threading.Thread(target=target, args=args, name=name, daemon=True)
        self._threads = [x for x in self._threads if x.is_alive()] + [t]
        t.start()

    def _accept_loop(self) -> None:
        lst = self._listener
        while not self._stop.is_set() and lst is not None:
            try:
                conn, _ = lst.accept()
            except TimeoutError:
                continue
            except OSError:
                break
            self.stats["connections"] += 1
            with self._lock:
                self._conns.add(conn)
            self._spawn(self._serve, "fake-nav350-conn", conn)

    # ------------------------------------------------------------------ clock

    def scan_start(self, k: int) -> float:
        """Host monotonic time at which revolution ``k`` starts."""
        return self.schedule.start(k)

    def scan_ms(self, k: int) -> int:
        """The sensor clock (ms) at revolution ``k``'s first beam: its ``timestampStart``."""
        return self.schedule.sensor_ms(k)

    def answerable(self, t: float) -> int:
        """The last revolution whose sweep ended and was processed by monotonic time ``t``."""
        return self.schedule.index_at(t - self.processing_s) - 1

    # ------------------------------------------------------------------ connection

    def _serve(self, conn: socket.socket) -> None:
        framer = make_framer(self.framing, self.max_frame)
        session = {"level": 0, "last_k": self.schedule.first - 1}
        try:
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 0 if self.nagle else 1)
            while not self._stop.is_set():
                conn.settimeout(SLICE_S)
                try:
                    data = conn.recv(1 << 16)
                except TimeoutError:
                    continue
                if not data:
                    break
                for payload in framer.feed(data):
                    self.stats["requests"] += 1
                    self._handle(conn, payload, session)
        except (OSError, _Closed):
            pass
        finally:
            with self._lock:
                self._conns.discard(conn)
            conn.close()

    def _send(self, conn: socket.socket, payload: bytes) -> None:
        conn.sendall(make_framer(self.framing).encode(payload))

    def _refuse(self, conn: socket.socket, code: int) -> None:
        self.stats[f"sfa_{code:X}"] += 1
        conn.sendall(make_framer(self.framing).encode(build_sfa(self.framing, code)))

    def _handle(self, conn: socket.socket, payload: bytes, session: dict[str, int]) -> None:
        f = self.framing
        try:
            tel = parse(payload, f)
        except TelegramError:
            self._refuse(conn, 0xC)
            return
        key = (tel.kind, tel.name)
        if tel.kind not in ("sMN", "sWN", "sRN"):
            self._refuse(conn, 0xF if tel.kind == "sEN" else 0xC)
            return
        if key == ("sMN", "mNPOSGetData"):
            self._get_data(conn, tel, session)
            return
        if key not in FIELDS and tel.kind != "sRN":
            self._refuse(conn, 2 if tel.kind == "sMN" else 3)
            return
        if tel.kind == "sRN":
            values = self.device.formats.get(tel.name)
            if values is None:
                self._refuse(conn, 3)
                return
            self._send(conn, build_values(f, "sRA", tel.name, *values))
            return
        try:
            values = tel.values()
        except TelegramError:
            self._refuse(conn, 5)
            return
        if tel.name == "SetAccessMode":
            level, password = values
            ok = PASSWORDS.get(level) == password
            session["level"] = level if ok else 0
            self._send(conn, build_values(f, "sAN", "SetAccessMode", int(ok)))
        elif session["level"] < 2:
            self._refuse(conn, 1 if tel.kind == "sMN" else 0xA)
        elif tel.name == "mNEVAChangeState":
            (mode,) = values
            self._send(conn, build(f, "sMA", "mNEVAChangeState"))
            err = 0 if mode <= MODE_NAVIGATION else 3
            if mode == MODE_NAVIGATION and self.refuse_navigation:
                err = 3
            if not err:
                self.device.mode = mode
            self._send(conn, build_values(f, "sAN", "mNEVAChangeState", err, self.device.mode))
        else:  # the sWN variables
            self.device.formats[tel.name] = values
            self._send(conn, build(f, "sWA", tel.name))

    # ------------------------------------------------------------------ mNPOSGetData

    def _get_data(self, conn: socket.socket, tel: Telegram, session: dict[str, int]) -> None:
        f = self.framing
        if session["level"] < 2:
            self._refuse(conn, 1)
            return
        try:
            wait, mask = tel.values()
        except TelegramError:
            self._refuse(conn, 5)
            return
        if wait > 1 or mask > 2:
            self._refuse(conn, 5)
            return
        fault = self.faults.pop()
        kind = fault.kind if fault else ""
        params = fault.params if fault else {}
        if kind != "coalesce":
            self._send(conn, build(f, "sMA", "mNPOSGetData"))
        if self.device.mode != MODE_NAVIGATION:
            self.stats["wrong_mode"] += 1
            self._send(conn, write_pose_data(f, PoseData(error_code=1, wait=wait, mask=mask)))
            return
        now = time.monotonic()
        done = self.answerable(now)  # a revolution still sweeping cannot be answered
        end = self.schedule.last
        if end is not None:
            done = min(done, end)
        if wait and not params.get("instant"):
            k = done if done > session["last_k"] else session["last_k"] + 1
        else:
            k = max(done, self.schedule.first)
        if end is not None and k > end:  # the sensor stopped turning: no answer comes
            self._sleep(float("inf"))
        send_at = max(now, self.scan_start(k + 1) + self.processing_s)
        session["last_k"] = k
        code = int(params.get("code", 4)) if kind == "error" else 0
        shift = int(params.get("ms", 500)) if kind == "backwards" else 0
        data = self._pose_data(k, self.feed.scan(k), wait, mask, code, shift)
        payload = write_pose_data(f, data)
        frame = make_framer(f).encode(payload)
        self._sleep(send_at - time.monotonic())
        if kind == "drop":
            raise _Closed
        if kind == "delay":
            self._sleep(float(params.get("seconds", 6.0)))
        if kind == "sfa":
            self._refuse(conn, int(params.get("code", 5)))
            return
        wall_start = self._wall_minus_mono_ns + round(self.scan_start(k) * 1e9)
        self.served.append((k, self.scan_ms(k), wall_start))
        self.sent.append((self.scan_ms(k), time.time_ns()))  # when the answer went to TCP
        self.stats["answers"] += 1
        if kind == "garbage":
            conn.sendall(params.get("data") or _garbage(f))
        elif kind == "oversize":
            size = int(params.get("size", self.max_frame + 1000))
            conn.sendall(make_framer(f).encode(b"sAN mNPOSGetData " + b"0" * size))
        if kind == "split":
            pieces = max(2, int(params.get("pieces", 5)))
            step = -(-len(frame) // pieces)
            for i in range(0, len(frame), step):
                conn.sendall(frame[i : i + step])
                self._sleep(float(params.get("pause", 0.01)))
        elif kind == "coalesce":
            conn.sendall(make_framer(f).encode(build(f, "sMA", "mNPOSGetData")) + frame)
        elif kind == "corrupt":
            cut = payload[: len(payload) * 2 // 3]
            if f == "cola-a":
                cut = cut[: cut.rfind(b" ")]
            conn.sendall(make_framer(f).encode(cut))
        else:
            conn.sendall(frame)

    def _sleep(self, seconds: float) -> None:
        """Wait, or raise _Closed when the fake stops; ``inf``: until it stops."""
        if seconds > 0 and self._stop.wait(None if math.isinf(seconds) else seconds):
            raise _Closed

    def _pose_data(
        self, k: int, fs: FakeScan, wait: int, mask: int, code: int, shift_ms: int
    ) -> PoseData:
        ms = (self.scan_ms(k) - shift_ms) % WRAP
        fmt = self.device.formats
        if code == 0 and fs.pose is None:
            code = 4
        d = PoseData(version=1, error_code=code, wait=wait, mask=mask)
        if code not in (0, 4):
            return d
        if code == 0 and fs.pose is not None:
            out_mode, show_opt = fmt["NPOSPoseDataFormat"]
            pose_opt = None
            if show_opt:
                pose_opt = PoseOpt(out_mode, ms, 5, 1, 0, min(len(fs.reflectors), 255))
            d.pose = Pose(*fs.pose, opt=pose_opt)
        if mask >= 1:
            lm_format, lm_opt, lm_filter = fmt["NLMDLandmarkDataFormat"]
            d.reflector_filter = lm_filter
            for i, (x, y, dist, phi) in enumerate(fs.reflectors):
                opt = ReflectorOpt(i, i + 1, 1, 0, 100, ms, 80, 4, 60000, 0, 0) if lm_opt else None
                if lm_format == 0:
                    d.reflectors.append(Reflector(cart=(x, y), polar=(dist, phi), opt=opt))
                else:
                    d.reflectors.append(Reflector(polar=(dist, phi), opt=opt))
        scan_on, rem_on = fmt["NAVScanDataFormat"]
        if mask >= 2 and scan_on:
            src = self.feed
            d.channels.append(
                Channel("DIST1", src.start_angle_mdeg, src.angle_res_mdeg, ms, fs.ranges_mm)
            )
            if rem_on:
                d.remission = Channel(
                    "RSSI1", src.start_angle_mdeg, src.angle_res_mdeg, ms, fs.remission
                )
        return d


def _wall_minus_mono_ns(tries: int = 5) -> int:
    """Epoch ns minus monotonic ns, read once: the tightest of a few paired readings (a
    thread switched out between the two reads would shift every stamp mapped with it)."""
    best: tuple[int, int] | None = None
    for _ in range(tries):
        before = time.monotonic_ns()
        wall = time.time_ns()
        after = time.monotonic_ns()
        if best is None or after - before < best[0]:
            best = (after - before, wall - (before + after) // 2)
    assert best is not None
    return best[1]


def _garbage(framing: str, size: int = 200) -> bytes:
    """Random bytes that contain no frame start (no STX in CoLa-A, no magic in CoLa-B)."""
    raw = bytearray(os.urandom(size))
    for i, b in enumerate(raw):
        if b == 0x02:
            raw[i] = 0x20
    return bytes(raw)
