"""Fuzz the framers and the telegram parser: malformed, truncated and mutated frames.

The parser may only raise its own TelegramError; the framers never raise. Each example
runs under a hypothesis deadline, so a hang or a quadratic blow-up fails the test. In all
about 4800 generated cases (each parsed once or twice) plus every truncation of
valid answers in both framings (about 5500).
"""

from __future__ import annotations

import random
from typing import Protocol

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drivers.nav350.cola import make_framer
from drivers.nav350.telegrams import TelegramError, parse, read_pose_data, write_pose_data
from tests.nav350_samples import pose_data

FRAMINGS = st.sampled_from(["cola-a", "cola-b"])


def fuzz(n: int) -> settings:
    return settings(
        max_examples=n, deadline=200, database=None, suppress_health_check=[HealthCheck.too_slow]
    )


VALID = {
    (f, n): write_pose_data(f, pose_data(n)) for f in ("cola-a", "cola-b") for n in (0, 3, 40, 200)
}


def check_parser(payload: bytes, framing: str) -> bool:
    """True if the payload parsed, False if it raised TelegramError (anything else fails)."""
    try:
        tel = parse(payload, framing)
        if (tel.kind, tel.name) == ("sAN", "mNPOSGetData"):
            read_pose_data(tel)
        else:
            tel.values()
    except TelegramError:
        return False
    return True


class Choices(Protocol):
    def op(self) -> str: ...
    def integer(self, lo: int, hi: int) -> int: ...
    def data(self, lo: int, hi: int) -> bytes: ...


def mutate(base: bytes, c: Choices) -> bytes:
    """1 to 6 flips, cuts, insertions, deletions or duplications of a valid payload."""
    out = bytearray(base)
    for _ in range(c.integer(1, 6)):
        op = c.op()
        if not out:
            break
        i = c.integer(0, len(out) - 1)
        if op == "flip":
            out[i] = c.integer(0, 255)
        elif op == "cut":
            del out[i:]
        elif op == "insert":
            out[i:i] = c.data(1, 8)
        elif op == "delete":
            del out[i : i + c.integer(1, 16)]
        else:
            j = c.integer(i, min(len(out), i + 32))
            out[i:i] = out[i:j]
    return bytes(out)


OPS = ["flip", "cut", "insert", "delete", "dup"]


class Drawn:
    def __init__(self, draw) -> None:  # noqa: ANN001
        self.draw = draw

    def op(self) -> str:
        return self.draw(st.sampled_from(OPS))

    def integer(self, lo: int, hi: int) -> int:
        return self.draw(st.integers(lo, hi))

    def data(self, lo: int, hi: int) -> bytes:
        return self.draw(st.binary(min_size=lo, max_size=hi))


class Seeded:
    def __init__(self, seed: int) -> None:
        self.rng = random.Random(seed)

    def op(self) -> str:
        return self.rng.choice(OPS)

    def integer(self, lo: int, hi: int) -> int:
        return self.rng.randint(lo, hi)

    def data(self, lo: int, hi: int) -> bytes:
        return self.rng.randbytes(self.rng.randint(lo, hi))


@st.composite
def mutated(draw):
    framing = draw(FRAMINGS)
    base = VALID[(framing, draw(st.sampled_from([0, 3, 40])))]
    return framing, mutate(base, Drawn(draw))


@fuzz(1500)
@given(mutated())
def test_mutated_answers_raise_only_telegram_error(case):
    framing, payload = case
    check_parser(payload, framing)


def test_every_truncation_raises_only_telegram_error():
    """Every prefix of eight valid answers (about 5500 frames), exhaustively."""
    count = 0
    for (framing, _), full in VALID.items():
        # CoLa-A has no length: a cut inside the last number leaves a valid, smaller one.
        last = full.rfind(b" ") if framing == "cola-a" else len(full)
        for cut in range(len(full)):
            try:
                read_pose_data(parse(full[:cut], framing))
            except TelegramError:
                count += 1
                continue
            assert cut > last, f"{framing}: a prefix of {cut} bytes parsed"
    assert count > 4000


TOKENS = st.sampled_from(
    [
        "sAN",
        "mNPOSGetData",
        "sFA",
        "sWA",
        "0",
        "1",
        "2",
        "FFFFFFFF",
        "+5",
        "-7",
        "DIST1",
        "RSSI1",
        "3F800000",
        "7FC00000",
        "5A0",
        "",
        "G",
        "1_0",
        "0x1",
        " ",
        "\u00e9",
    ]
)


@fuzz(1000)
@given(st.lists(TOKENS, max_size=24))
def test_cola_a_token_soup_raises_only_telegram_error(tokens):
    check_parser(" ".join(tokens).encode("utf-8"), "cola-a")


@fuzz(1500)
@given(FRAMINGS, st.binary(max_size=300))
def test_random_bytes_raise_only_telegram_error(framing, payload):
    check_parser(payload, framing)
    check_parser(b"sAN mNPOSGetData " + payload, framing)


@fuzz(800)
@given(
    FRAMINGS,
    st.lists(st.binary(max_size=64), max_size=12),
    st.lists(st.integers(1, 50), min_size=1, max_size=20),
)
def test_framer_never_raises_and_keeps_whole_frames(framing, junk, steps):
    """Whole frames between arbitrary junk in arbitrary read sizes: no exception, bounded
    output, and a valid frame after a clean boundary always comes out."""
    framer = make_framer(framing, max_frame=4096)
    good = framer.encode(VALID[(framing, 3)])
    stream = b"".join(junk) + good
    pos = 0
    out: list[bytes] = []
    i = 0
    while pos < len(stream):
        step = steps[i % len(steps)]
        out += framer.feed(stream[pos : pos + step])
        pos += step
        i += 1
    assert all(len(p) <= 4096 for p in out)
    for p in out:
        check_parser(p, framing)
    # After a reset (what the client does on reconnect) a clean frame always parses.
    framer.reset()
    assert framer.feed(good) == [VALID[(framing, 3)]]


def test_mutations_reach_both_outcomes():
    """The mutations (seeded, as the fuzz draws them) are neither all rejected nor all
    accepted: they reach the parser's checks, not only its first token."""
    outcomes = {True: 0, False: 0}
    c = Seeded(0)
    for k in range(600):
        framing = ("cola-a", "cola-b")[k % 2]
        base = VALID[(framing, (0, 3, 40)[k % 3])]
        outcomes[check_parser(mutate(base, c), framing)] += 1
    assert outcomes[False] > 300 and outcomes[True] > 5, outcomes
