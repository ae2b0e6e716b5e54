"""Fuzz the framers and the telegram parser: malformed, truncated and mutated frames.

The parser may only raise its own TelegramError; the framers never raise. Each example
runs under a hypothesis deadline, so a hang or a quadratic blow-up fails the test. In all
about 4800 generated cases (each parsed once or twice) plus every truncation of
valid answers in both framings (about 4900).
"""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drivers.nav350.cola import make_framer
from drivers.nav350.telegrams import (
    Channel,
    Pose,
    PoseData,
    PoseOpt,
    Reflector,
    ReflectorOpt,
    TelegramError,
    parse,
    read_pose_data,
    write_pose_data,
)

FRAMINGS = st.sampled_from(["cola-a", "cola-b"])


def fuzz(n: int) -> settings:
    return settings(
        max_examples=n, deadline=200, database=None, suppress_health_check=[HealthCheck.too_slow]
    )


COUNTER = {"parsed": 0, "errors": 0}


def _valid(framing: str, n: int) -> bytes:
    vals = np.arange(n, dtype=np.uint32) * 37
    d = PoseData(
        pose=Pose(-1, 2, 3, PoseOpt(0, 4, -5, 1, 0, 2)),
        reflector_filter=1,
        reflectors=[Reflector((1, -2), (3, 4), ReflectorOpt(*range(11)))],
        channels=[Channel("DIST1", 0, 250, 9, vals)],
        remission=Channel("RSSI1", 0, 250, 9, vals % 65536),
    )
    return write_pose_data(framing, d)


VALID = {(f, n): _valid(f, n) for f in ("cola-a", "cola-b") for n in (0, 3, 40, 200)}


def check_parser(payload: bytes, framing: str) -> None:
    try:
        tel = parse(payload, framing)
        if (tel.kind, tel.name) == ("sAN", "mNPOSGetData"):
            read_pose_data(tel)
        else:
            tel.values()
        COUNTER["parsed"] += 1
    except TelegramError:
        COUNTER["errors"] += 1


@st.composite
def mutated(draw):
    framing = draw(FRAMINGS)
    base = bytearray(VALID[(framing, draw(st.sampled_from([0, 3, 40])))])
    for _ in range(draw(st.integers(1, 6))):
        op = draw(st.sampled_from(["flip", "cut", "insert", "delete", "dup"]))
        if not base:
            break
        i = draw(st.integers(0, len(base) - 1))
        if op == "flip":
            base[i] = draw(st.integers(0, 255))
        elif op == "cut":
            del base[i:]
        elif op == "insert":
            base[i:i] = draw(st.binary(min_size=1, max_size=8))
        elif op == "delete":
            del base[i : i + draw(st.integers(1, 16))]
        else:
            j = draw(st.integers(i, min(len(base), i + 32)))
            base[i:i] = base[i:j]
    return framing, bytes(base)


@fuzz(1500)
@given(mutated())
def test_mutated_answers_raise_only_telegram_error(case):
    framing, payload = case
    check_parser(payload, framing)


def test_every_truncation_raises_only_telegram_error():
    """Every prefix of eight valid answers (about 4900 frames), exhaustively."""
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


def test_fuzz_exercised_both_outcomes():
    """The mutations were not all rejected (or all accepted): the fuzz reached the parser."""
    assert COUNTER["errors"] > 1000
    assert COUNTER["parsed"] > 0
