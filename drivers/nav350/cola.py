"""CoLa-A and CoLa-B framing: wrap one payload, and split a TCP byte stream into payloads.

A framer is fed whatever ``recv`` returned (a frame split across reads, several frames in
one read, garbage between frames) and returns the complete payloads. It never raises on
bad input: it resynchronises and counts what it dropped in ``FrameStats``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

STX = 0x02
ETX = 0x03
MAGIC = b"\x02\x02\x02\x02"
DEFAULT_MAX_FRAME = 1 << 16  # bytes of payload; a NAV350 answer is at most about 35 kB
_SKIP_LIMIT = 1 << 20  # a CoLa-B length above this is taken for a corrupt header
FRAMINGS = ("cola-a", "cola-b")


@dataclass
class FrameStats:
    """What a framer delivered and dropped since it was made."""

    frames: int = 0
    garbage_bytes: int = 0  # bytes outside any frame, and fragments of broken frames
    truncated: int = 0  # frames cut short by the start of another
    oversized: int = 0  # frames longer than max_frame, dropped whole
    bad_checksum: int = 0  # CoLa-B frames whose XOR checksum did not match


def xor_checksum(payload: bytes) -> int:
    """CoLa-B checksum: XOR of all payload bytes."""
    if not payload:
        return 0
    return int(np.bitwise_xor.reduce(np.frombuffer(payload, dtype=np.uint8)))


def encode_cola_a(payload: bytes) -> bytes:
    if STX in payload or ETX in payload:
        raise ValueError("a CoLa-A payload cannot contain STX (0x02) or ETX (0x03)")
    return b"\x02" + payload + b"\x03"


def encode_cola_b(payload: bytes) -> bytes:
    return MAGIC + len(payload).to_bytes(4, "big") + payload + bytes((xor_checksum(payload),))


class ColaAFramer:
    """Split STX ... ETX frames; resynchronise on the next STX after anything broken."""

    framing = "cola-a"

    def __init__(self, max_frame: int = DEFAULT_MAX_FRAME) -> None:
        self.max_frame = max_frame
        self.stats = FrameStats()
        self._buf = bytearray()
        self._state = 0  # 0 between frames, 1 inside a frame (buf[0] is its STX), 2 discarding
        self._checked = 0  # inside a frame: bytes of buf already searched for ETX

    @staticmethod
    def encode(payload: bytes) -> bytes:
        return encode_cola_a(payload)

    def reset(self) -> None:
        self._buf.clear()
        self._state = 0
        self._checked = 0

    def feed(self, data: bytes) -> list[bytes]:
        buf = self._buf
        buf += data
        out: list[bytes] = []
        st = self.stats
        n = len(buf)
        pos = 0
        while pos < n:
            if self._state == 0:
                i = buf.find(b"\x02", pos)
                if i < 0:
                    st.garbage_bytes += n - pos
                    pos = n
                    break
                st.garbage_bytes += i - pos
                pos = i
                self._state = 1
                self._checked = pos + 1
            if self._state == 1:
                j = buf.find(b"\x03", self._checked)
                end = n if j < 0 else j
                k = buf.find(b"\x02", self._checked, end)
                if k >= 0:  # another frame starts before this one ended
                    st.truncated += 1
                    st.garbage_bytes += k - pos
                    pos = k
                    self._checked = k + 1
                    continue
                if j < 0:
                    if n - pos - 1 > self.max_frame:
                        st.oversized += 1
                        st.garbage_bytes += n - pos
                        self._state = 2
                        pos = n
                    else:
                        self._checked = n
                    break
                if j - pos - 1 > self.max_frame:
                    st.oversized += 1
                    st.garbage_bytes += j + 1 - pos
                else:
                    out.append(bytes(buf[pos + 1 : j]))
                    st.frames += 1
                pos = j + 1
                self._state = 0
                continue
            # state 2: drop the rest of an oversized frame, up to its ETX or the next STX
            j = buf.find(b"\x03", pos)
            k = buf.find(b"\x02", pos, n if j < 0 else j)
            if k >= 0:
                st.garbage_bytes += k - pos
                pos = k
                self._state = 0
            elif j >= 0:
                st.garbage_bytes += j + 1 - pos
                pos = j + 1
                self._state = 0
            else:
                st.garbage_bytes += n - pos
                pos = n
        del buf[:pos]
        if self._state == 1:
            self._checked -= pos
        return out


class ColaBFramer:
    """Split 02020202 | u32 length | payload | XOR frames; resynchronise on bad ones."""

    framing = "cola-b"

    def __init__(self, max_frame: int = DEFAULT_MAX_FRAME) -> None:
        self.max_frame = max_frame
        self.stats = FrameStats()
        self._buf = bytearray()
        self._skip = 0  # bytes of an oversized frame still to drop

    @staticmethod
    def encode(payload: bytes) -> bytes:
        return encode_cola_b(payload)

    def reset(self) -> None:
        self._buf.clear()
        self._skip = 0

    def feed(self, data: bytes) -> list[bytes]:
        buf = self._buf
        buf += data
        out: list[bytes] = []
        st = self.stats
        n = len(buf)
        pos = 0
        while pos < n:
            if self._skip:
                take = min(self._skip, n - pos)
                self._skip -= take
                st.garbage_bytes += take
                pos += take
                continue
            i = buf.find(MAGIC, pos)
            if i < 0:
                keep = 0  # a magic may be cut by the end of this read
                while keep < 3 and n - keep - 1 >= pos and buf[n - keep - 1] == STX:
                    keep += 1
                st.garbage_bytes += n - keep - pos
                pos = n - keep
                break
            st.garbage_bytes += i - pos
            pos = i
            if n - pos < 8:
                break
            length = int.from_bytes(buf[pos + 4 : pos + 8], "big")
            if length > self.max_frame:
                if length > _SKIP_LIMIT:  # not a believable header: look for the next magic
                    st.garbage_bytes += 1
                    pos += 1
                else:
                    st.oversized += 1
                    st.garbage_bytes += 8
                    self._skip = length + 1
                    pos += 8
                continue
            if n - pos < 9 + length:
                break
            payload = bytes(buf[pos + 8 : pos + 8 + length])
            if xor_checksum(payload) != buf[pos + 8 + length]:
                st.bad_checksum += 1
                st.garbage_bytes += 1
                pos += 1
                continue
            out.append(payload)
            st.frames += 1
            pos += 9 + length
        del buf[:pos]
        return out


def make_framer(framing: str, max_frame: int = DEFAULT_MAX_FRAME) -> ColaAFramer | ColaBFramer:
    if framing == "cola-a":
        return ColaAFramer(max_frame)
    if framing == "cola-b":
        return ColaBFramer(max_frame)
    raise ValueError(f"unknown framing {framing!r}; known: {list(FRAMINGS)}")
