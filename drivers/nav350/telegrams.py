"""SOPAS telegrams of the NAV350: build and parse them in CoLa-A (text) or CoLa-B (binary).

One set of typed readers and writers serves both framings, so each telegram is described
once: the start-up requests and answers by a tuple of field types, the ``mNPOSGetData``
answer by ``write_pose_data`` / ``read_pose_data``. Every parse failure is a
``TelegramError`` naming the field; nothing else is raised on bad input.
"""

from __future__ import annotations

import re
import struct
from dataclasses import dataclass, field

import numpy as np

REQUEST_KINDS = ("sRN", "sWN", "sMN", "sEN")
ANSWER_KINDS = ("sRA", "sWA", "sAN", "sMA", "sEA", "sFA")
KINDS = REQUEST_KINDS + ANSWER_KINDS

SFA_NAMES = {
    1: "access denied",
    2: "unknown method",
    3: "unknown variable",
    4: "local condition failed",
    5: "invalid data",
    6: "unknown error",
    7: "buffer overflow",
    8: "buffer underflow",
    9: "unknown type",
    0xA: "write access denied",
    0xB: "unknown name-server command",
    0xC: "unknown CoLa command",
    0xD: "server busy",
    0xE: "flex out of bounds",
    0xF: "unknown event",
    0x10: "CoLa-A value overflow",
    0x11: "CoLa-A invalid character",
}
ERROR_CODES = {
    0: "none",
    1: "wrong operating mode",
    2: "asynchronous method terminated",
    3: "invalid data",
    4: "no position available",
    5: "timeout",
    6: "method already active",
    7: "general error",
}
MODE_STANDBY = 1  # mNEVAChangeState modes used (0 power down, 2 mapping, 3 landmark)
MODE_NAVIGATION = 4

# Argument types of the fixed-layout telegrams, by (kind, name).
FIELDS: dict[tuple[str, str], tuple[str, ...]] = {
    ("sMN", "SetAccessMode"): ("u8", "u32"),
    ("sAN", "SetAccessMode"): ("u8",),
    ("sMN", "mNEVAChangeState"): ("u8",),
    ("sAN", "mNEVAChangeState"): ("u8", "u8"),
    ("sWN", "NEVACurrLayer"): ("u16",),
    ("sWN", "NLMDLandmarkDataFormat"): ("u8", "u8", "u8"),
    ("sWN", "NAVScanDataFormat"): ("u8", "u8"),
    ("sWN", "NPOSPoseDataFormat"): ("u8", "u8"),
    ("sMN", "mNPOSGetData"): ("u8", "u8"),
}
for _kind, _name in list(FIELDS):  # a write is acknowledged bare; a read returns the values
    if _kind == "sWN":
        FIELDS[("sWA", _name)] = ()
        FIELDS[("sRN", _name)] = ()
        FIELDS[("sRA", _name)] = FIELDS[(_kind, _name)]

MAX_BEAMS = 7200  # no NAV350 channel has more values (1440 at 0.25 deg)
# A channel's scaleFactor (1.0 in practice) and scaleOffset (0.0) beyond these: garbage
# (a negative scale gives negative ranges; 3.4e38 overflows float32).
MAX_SCALE = 1e6
MAX_OFFSET = 1e9

_BITS = {"u8": 8, "u16": 16, "u32": 32}
_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*\Z")
_HEX = re.compile(r"[0-9A-Fa-f]{1,8}\Z")
_DEC = re.compile(r"[+-][0-9]{1,10}\Z")
_HEX_LIST = re.compile(r"[0-9A-Fa-f]{1,8}(?: [0-9A-Fa-f]{1,8})*\Z")


class TelegramError(ValueError):
    """A telegram that cannot be parsed (or built); the message names the field."""


# ---------------------------------------------------------------------------- readers


class AsciiReader:
    """Typed reads from CoLa-A tokens: hex numbers (or signed decimal), hex IEEE floats."""

    def __init__(self, tokens: list[str]) -> None:
        self._t = tokens
        self._i = 0

    def _next(self, what: str) -> str:
        if self._i >= len(self._t):
            raise TelegramError(f"telegram ends before {what}")
        tok = self._t[self._i]
        self._i += 1
        return tok

    def _int(self, what: str) -> tuple[int, bool]:
        tok = self._next(what)
        if _HEX.match(tok):
            return int(tok, 16), False
        if _DEC.match(tok):
            return int(tok, 10), True
        raise TelegramError(f"{what}: {tok[:20]!r} is not a number")

    def uint(self, bits: int, what: str) -> int:
        value, _ = self._int(what)
        if not 0 <= value < 1 << bits:
            raise TelegramError(f"{what}: {value} is out of range for u{bits}")
        return value

    def u8(self, what: str) -> int:
        return self.uint(8, what)

    def u16(self, what: str) -> int:
        return self.uint(16, what)

    def u32(self, what: str) -> int:
        return self.uint(32, what)

    def i32(self, what: str) -> int:
        value, decimal = self._int(what)
        if decimal:
            if not -(1 << 31) <= value < 1 << 31:
                raise TelegramError(f"{what}: {value} is out of range for i32")
            return value
        return value - (1 << 32) if value >= 1 << 31 else value

    def f32(self, what: str) -> float:
        """IEEE-754 bits in hex; devices send 8 digits but, as SICK's drivers (strtoul), any
        width up to 8 is read as the bit pattern: ``3F800000`` is 1.0, ``0`` is 0.0."""
        tok = self._next(what)
        if not _HEX.match(tok):
            raise TelegramError(f"{what}: {tok[:20]!r} is not 1 to 8 hex digits of a float")
        return struct.unpack(">f", int(tok, 16).to_bytes(4, "big"))[0]

    def tag(self, size: int, what: str) -> str:
        tok = self._next(what)
        if len(tok) != size:
            raise TelegramError(f"{what}: expected a {size}-character tag, got {tok[:20]!r}")
        return tok

    def uint_array(self, bits: int, n: int, what: str) -> np.ndarray:
        if self._i + n > len(self._t):
            raise TelegramError(f"telegram ends inside {what} ({n} values announced)")
        toks = self._t[self._i : self._i + n]
        self._i += n
        if not n:
            return np.zeros(0, dtype=np.uint32)
        if not _HEX_LIST.match(" ".join(toks)):
            raise TelegramError(f"{what}: a value is not a hex number")
        values = np.array([int(t, 16) for t in toks], dtype=np.uint32)
        if bits < 32 and int(values.max()) >= 1 << bits:
            raise TelegramError(f"{what}: a value is out of range for u{bits}")
        return values

    def done(self, what: str) -> None:
        if self._i != len(self._t):
            raise TelegramError(f"{what}: {len(self._t) - self._i} unexpected trailing values")


class BinaryReader:
    """Typed big-endian reads from CoLa-B argument bytes."""

    def __init__(self, data: bytes) -> None:
        self._d = data
        self._p = 0

    def _take(self, size: int, what: str) -> int:
        p = self._p
        if p + size > len(self._d):
            raise TelegramError(f"telegram ends inside {what}")
        self._p = p + size
        return p

    def uint(self, bits: int, what: str) -> int:
        size = bits // 8
        p = self._take(size, what)
        return int.from_bytes(self._d[p : p + size], "big")

    def u8(self, what: str) -> int:
        return self.uint(8, what)

    def u16(self, what: str) -> int:
        return self.uint(16, what)

    def u32(self, what: str) -> int:
        return self.uint(32, what)

    def i32(self, what: str) -> int:
        p = self._take(4, what)
        return int.from_bytes(self._d[p : p + 4], "big", signed=True)

    def f32(self, what: str) -> float:
        p = self._take(4, what)
        return struct.unpack_from(">f", self._d, p)[0]

    def tag(self, size: int, what: str) -> str:
        p = self._take(size, what)
        raw = self._d[p : p + size]
        if not raw.isascii() or not raw.isalnum():
            raise TelegramError(f"{what}: {raw!r} is not a tag")
        return raw.decode("ascii")

    def uint_array(self, bits: int, n: int, what: str) -> np.ndarray:
        size = bits // 8
        p = self._take(size * n, what)
        dtype = ">u4" if bits == 32 else ">u2" if bits == 16 else "u1"
        return np.frombuffer(self._d, dtype=dtype, count=n, offset=p).astype(np.uint32)

    def done(self, what: str) -> None:
        if self._p != len(self._d):
            raise TelegramError(f"{what}: {len(self._d) - self._p} unexpected trailing bytes")


# ---------------------------------------------------------------------------- writers


def _check_uint(value: int, bits: int, what: str) -> int:
    value = int(value)
    if not 0 <= value < 1 << bits:
        raise TelegramError(f"cannot send {what}={value}: out of range for u{bits}")
    return value


class _TypedWriter:
    """The typed writes both framings share; subclasses put the checked values."""

    def uint(self, bits: int, value: int, what: str = "value") -> None:
        self._put_uint(bits, _check_uint(value, bits, what))

    def u8(self, value: int, what: str = "u8") -> None:
        self.uint(8, value, what)

    def u16(self, value: int, what: str = "u16") -> None:
        self.uint(16, value, what)

    def u32(self, value: int, what: str = "u32") -> None:
        self.uint(32, value, what)

    def i32(self, value: int, what: str = "i32") -> None:
        value = int(value)
        if not -(1 << 31) <= value < 1 << 31:
            raise TelegramError(f"cannot send {what}={value}: out of range for i32")
        self._put_i32(value)

    def uint_array(self, bits: int, values: np.ndarray, what: str = "values") -> None:
        arr = np.asarray(values)
        if arr.size and (int(arr.min()) < 0 or int(arr.max()) >= 1 << bits):
            raise TelegramError(f"cannot send {what}: a value is out of range for u{bits}")
        self._put_array(bits, arr)

    def _put_uint(self, bits: int, value: int) -> None:
        raise NotImplementedError

    def _put_i32(self, value: int) -> None:
        raise NotImplementedError

    def _put_array(self, bits: int, arr: np.ndarray) -> None:
        raise NotImplementedError


class AsciiWriter(_TypedWriter):
    """Typed writes as CoLa-A tokens (upper-case hex, two's complement, IEEE hex floats)."""

    def __init__(self) -> None:
        self.tokens: list[str] = []

    def _put_uint(self, bits: int, value: int) -> None:
        self.tokens.append(f"{value:X}")

    def _put_i32(self, value: int) -> None:
        self.tokens.append(f"{value & 0xFFFFFFFF:X}")

    def _put_array(self, bits: int, arr: np.ndarray) -> None:
        self.tokens.extend(map("{:X}".format, arr.tolist()))

    def f32(self, value: float, what: str = "f32") -> None:
        self.tokens.append(struct.pack(">f", value).hex().upper())

    def tag(self, text: str, what: str = "tag") -> None:
        self.tokens.append(text)

    def args(self) -> bytes:
        return " ".join(self.tokens).encode("ascii")


class BinaryWriter(_TypedWriter):
    """Typed big-endian writes for CoLa-B."""

    def __init__(self) -> None:
        self.data = bytearray()

    def _put_uint(self, bits: int, value: int) -> None:
        self.data += value.to_bytes(bits // 8, "big")

    def _put_i32(self, value: int) -> None:
        self.data += value.to_bytes(4, "big", signed=True)

    def _put_array(self, bits: int, arr: np.ndarray) -> None:
        dtype = ">u4" if bits == 32 else ">u2" if bits == 16 else "u1"
        self.data += arr.astype(dtype).tobytes()

    def f32(self, value: float, what: str = "f32") -> None:
        self.data += struct.pack(">f", value)

    def tag(self, text: str, what: str = "tag") -> None:
        self.data += text.encode("ascii")

    def args(self) -> bytes:
        return bytes(self.data)


Reader = AsciiReader | BinaryReader
Writer = AsciiWriter | BinaryWriter


def writer_for(framing: str) -> Writer:
    return AsciiWriter() if framing == "cola-a" else BinaryWriter()


# ---------------------------------------------------------------------------- telegrams


@dataclass
class Telegram:
    """A parsed telegram: command kind, name (empty for sFA), and a reader on its arguments."""

    kind: str
    name: str
    args: Reader
    sfa_code: int | None = None

    def values(self) -> tuple[int, ...]:
        """The fixed fields of this telegram (``FIELDS``), checked to the last byte."""
        types = FIELDS.get((self.kind, self.name))
        if types is None:
            raise TelegramError(f"{self.kind} {self.name}: no fixed layout known")
        out = tuple(self.args.uint(_BITS[t], f"{self.name} field {i}") for i, t in enumerate(types))
        self.args.done(f"{self.kind} {self.name}")
        return out


def build(framing: str, kind: str, name: str, args: bytes = b"") -> bytes:
    """The payload (without framing) of ``kind name args``."""
    head = f"{kind} {name}".encode("ascii")
    if not args:
        return head
    return head + b" " + args


def build_values(framing: str, kind: str, name: str, *values: int) -> bytes:
    """The payload of a fixed-layout telegram (``FIELDS``)."""
    types = FIELDS.get((kind, name), ())
    if len(types) != len(values):
        raise TelegramError(f"{kind} {name} takes {len(types)} values, got {len(values)}")
    w = writer_for(framing)
    for i, (t, v) in enumerate(zip(types, values, strict=True)):
        w.uint(_BITS[t], v, f"{name} field {i}")
    return build(framing, kind, name, w.args())


def build_sfa(framing: str, code: int) -> bytes:
    if framing == "cola-a":
        return f"sFA {_check_uint(code, 16, 'sFA code'):X}".encode("ascii")
    return b"sFA " + _check_uint(code, 16, "sFA code").to_bytes(2, "big")


def parse(payload: bytes, framing: str) -> Telegram:
    """Parse one payload (framing removed) into a Telegram; TelegramError if malformed."""
    return _parse_a(payload) if framing == "cola-a" else _parse_b(payload)


def _check_kind_name(kind: str, name: str) -> None:
    if kind not in KINDS:
        raise TelegramError(f"unknown command type {kind[:10]!r}")
    if not _NAME.match(name):
        raise TelegramError(f"{kind}: {name[:40]!r} is not a telegram name")


def _parse_a(payload: bytes) -> Telegram:
    if not payload.isascii():
        raise TelegramError("CoLa-A telegram contains a non-ASCII byte")
    tokens = payload.decode("ascii").split(" ")
    if "" in tokens:
        raise TelegramError("CoLa-A telegram has an empty token (double or edge space)")
    kind = tokens[0]
    if kind == "sFA":
        if len(tokens) != 2:
            raise TelegramError("sFA must carry exactly one error code")
        code = AsciiReader(tokens[1:]).u16("sFA code")
        return Telegram("sFA", "", AsciiReader([]), code)
    if len(tokens) < 2:
        raise TelegramError(f"telegram {kind[:10]!r} has no name")
    _check_kind_name(kind, tokens[1])
    return Telegram(kind, tokens[1], AsciiReader(tokens[2:]))


def _parse_b(payload: bytes) -> Telegram:
    if len(payload) < 4 or payload[3:4] != b" ":
        raise TelegramError("CoLa-B telegram does not start with a command type and a space")
    raw_kind = payload[:3]
    kind = raw_kind.decode("ascii") if raw_kind.isascii() else "?"
    if kind == "sFA":
        code_bytes = payload[4:]
        if len(code_bytes) not in (1, 2):
            raise TelegramError("sFA must carry a u8 or u16 error code")
        return Telegram("sFA", "", BinaryReader(b""), int.from_bytes(code_bytes, "big"))
    end = payload.find(b" ", 4)
    raw_name = payload[4:] if end < 0 else payload[4:end]
    if not raw_name.isascii():
        raise TelegramError(f"{kind}: telegram name is not ASCII")
    _check_kind_name(kind, raw_name.decode("ascii"))
    args = b"" if end < 0 else payload[end + 1 :]
    return Telegram(kind, raw_name.decode("ascii"), BinaryReader(args))


# ---------------------------------------------------------------------------- mNPOSGetData


@dataclass
class PoseOpt:
    output_mode: int
    timestamp_ms: int
    mean_dev: int
    nav_mode: int
    info_state: int
    n_used_reflectors: int


@dataclass
class Pose:
    """The sensor's pose in the reflector map: mm, mdeg (0..360000)."""

    x_mm: int
    y_mm: int
    phi_mdeg: int
    opt: PoseOpt | None = None


@dataclass
class ReflectorOpt:
    local_id: int
    global_id: int
    type: int
    sub_type: int
    quality: int
    timestamp_ms: int
    size: int
    hit_count: int
    mean_echo: int
    start_index: int
    end_index: int


@dataclass
class Reflector:
    cart: tuple[int, int] | None = None  # x, y mm
    polar: tuple[int, int] | None = None  # dist mm, phi mdeg
    opt: ReflectorOpt | None = None


@dataclass(eq=False)
class Channel:
    """One scan channel: DIST1 (mm), ANGL1 (mdeg) or RSSI1 (remission)."""

    name: str
    start_angle_mdeg: int
    angle_res_mdeg: int
    timestamp_ms: int
    values: np.ndarray  # uint32
    scale: float = 1.0
    offset: float = 0.0


@dataclass
class PoseData:
    """The whole ``sAN mNPOSGetData`` answer; absent blocks are None / empty."""

    version: int = 1
    error_code: int = 0
    wait: int = 1
    mask: int = 2
    pose: Pose | None = None
    reflector_filter: int | None = None  # None: lmValid 0
    reflectors: list[Reflector] = field(default_factory=list)
    channels: list[Channel] = field(default_factory=list)
    remission: Channel | None = None

    def channel(self, name: str) -> Channel | None:
        return next((c for c in self.channels if c.name == name), None)


_REFL_OPT = (
    ("u16", "local_id"),
    ("u16", "global_id"),
    ("u8", "type"),
    ("u16", "sub_type"),
    ("u16", "quality"),
    ("u32", "timestamp_ms"),
    ("u16", "size"),
    ("u16", "hit_count"),
    ("u16", "mean_echo"),
    ("u16", "start_index"),
    ("u16", "end_index"),
)


def _flag(r: Reader, what: str) -> bool:
    v = r.u16(what)
    if v > 1:
        raise TelegramError(f"{what} must be 0 or 1, got {v}")
    return v == 1


def _angle(r: Reader, what: str) -> int:
    v = r.u32(what)
    if v > 360000:
        raise TelegramError(f"{what}: {v} mdeg is beyond 360000")
    return v


def _read_channel(r: Reader, names: tuple[str, ...], bits: int, what: str) -> Channel:
    name = r.tag(5, f"{what} name")
    if name not in names:
        raise TelegramError(f"{what}: channel {name!r}, expected one of {list(names)}")
    scale = r.f32(f"{name} scaleFactor")
    offset = r.f32(f"{name} scaleOffset")
    if not (0.0 < scale <= MAX_SCALE and abs(offset) <= MAX_OFFSET):  # NaN fails too
        raise TelegramError(
            f"{name}: scale {scale} / offset {offset} unusable (the scale must be in "
            f"(0, {MAX_SCALE:g}], the offset within +-{MAX_OFFSET:g})"
        )
    start = r.i32(f"{name} startAngle")
    if not -360000 <= start <= 360000:
        raise TelegramError(f"{name} startAngle {start} mdeg is out of range")
    res = r.u16(f"{name} angleRes")
    if res == 0:
        raise TelegramError(f"{name} angleRes is 0")
    stamp = r.u32(f"{name} timestampStart")
    n = r.u16(f"{name} count")
    if n > MAX_BEAMS:
        raise TelegramError(f"{name}: {n} values, at most {MAX_BEAMS} expected")
    values = r.uint_array(bits, n, f"{name} values")
    return Channel(name, start, res, stamp, values, scale, offset)


def read_pose_data(tel: Telegram) -> PoseData:
    """Decode an ``sAN mNPOSGetData`` answer; TelegramError names the broken field."""
    if (tel.kind, tel.name) != ("sAN", "mNPOSGetData"):
        raise TelegramError(f"expected sAN mNPOSGetData, got {tel.kind} {tel.name}")
    r = tel.args
    d = PoseData(r.u16("version"), r.u8("errorCode"), r.u8("wait"), r.u8("mask"))
    if _flag(r, "poseValid"):
        pose = Pose(r.i32("pose x"), r.i32("pose y"), _angle(r, "pose phi"))
        if _flag(r, "pose optValid"):
            pose.opt = PoseOpt(
                r.u8("outputMode"),
                r.u32("pose timestamp"),
                r.i32("meanDev"),
                r.u8("navMode"),
                r.u32("infoState"),
                r.u8("nUsedRefl"),
            )
        d.pose = pose
    if _flag(r, "lmValid"):
        d.reflector_filter = r.u8("reflector filter")
        n = r.u16("reflector count")
        for i in range(n):
            what = f"reflector {i}"
            refl = Reflector()
            if _flag(r, f"{what} cartValid"):
                refl.cart = (r.i32(f"{what} x"), r.i32(f"{what} y"))
            if _flag(r, f"{what} polarValid"):
                refl.polar = (r.u32(f"{what} dist"), _angle(r, f"{what} phi"))
            if _flag(r, f"{what} optValid"):
                refl.opt = ReflectorOpt(
                    *(r.uint(_BITS[t], f"{what} {name}") for t, name in _REFL_OPT)
                )
            d.reflectors.append(refl)
    n_channels = r.u16("nChannels")
    if n_channels > 2:
        raise TelegramError(f"nChannels {n_channels}: at most 2 (DIST1, ANGL1)")
    for i in range(n_channels):
        d.channels.append(_read_channel(r, ("DIST1", "ANGL1"), 32, f"scan channel {i}"))
    if _flag(r, "rssiValid"):
        d.remission = _read_channel(r, ("RSSI1",), 16, "remission")
    r.done("sAN mNPOSGetData")
    return d


def _write_channel(w: Writer, c: Channel, bits: int) -> None:
    w.tag(c.name)
    w.f32(c.scale)
    w.f32(c.offset)
    w.i32(c.start_angle_mdeg, f"{c.name} startAngle")
    w.u16(c.angle_res_mdeg, f"{c.name} angleRes")
    w.u32(c.timestamp_ms, f"{c.name} timestampStart")
    w.u16(len(c.values), f"{c.name} count")
    w.uint_array(bits, c.values, f"{c.name} values")


def write_pose_data(framing: str, d: PoseData) -> bytes:
    """The payload of an ``sAN mNPOSGetData`` answer carrying ``d``; every block flag is sent."""
    w = writer_for(framing)
    w.u16(d.version, "version")
    w.u8(d.error_code, "errorCode")
    w.u8(d.wait, "wait")
    w.u8(d.mask, "mask")
    w.u16(d.pose is not None)
    if d.pose is not None:
        p = d.pose
        w.i32(p.x_mm, "pose x")
        w.i32(p.y_mm, "pose y")
        w.u32(p.phi_mdeg, "pose phi")
        w.u16(p.opt is not None)
        if p.opt is not None:
            o = p.opt
            w.u8(o.output_mode)
            w.u32(o.timestamp_ms, "pose timestamp")
            w.i32(o.mean_dev)
            w.u8(o.nav_mode)
            w.u32(o.info_state)
            w.u8(o.n_used_reflectors)
    w.u16(d.reflector_filter is not None)
    if d.reflector_filter is not None:
        w.u8(d.reflector_filter)
        w.u16(len(d.reflectors), "reflector count")
        for refl in d.reflectors:
            w.u16(refl.cart is not None)
            if refl.cart is not None:
                w.i32(refl.cart[0])
                w.i32(refl.cart[1])
            w.u16(refl.polar is not None)
            if refl.polar is not None:
                w.u32(refl.polar[0])
                w.u32(refl.polar[1])
            w.u16(refl.opt is not None)
            if refl.opt is not None:
                for t, name in _REFL_OPT:
                    w.uint(_BITS[t], getattr(refl.opt, name), name)
    w.u16(len(d.channels), "nChannels")
    for c in d.channels:
        _write_channel(w, c, 32)
    w.u16(d.remission is not None)
    if d.remission is not None:
        _write_channel(w, d.remission, 16)
    return build(framing, "sAN", "mNPOSGetData", w.args())
