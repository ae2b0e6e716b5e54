"""Golden telegrams (tests/golden/nav350.py, written by hand from the device's telegram
listing): the driver parses them to the documented values, the writer and the fake produce
exactly them.

The fake and the client share one writer and parser, so a protocol error in both would
pass every round trip; these bytes come from the protocol description instead.
"""

from __future__ import annotations

import socket
from functools import reduce

import numpy as np
import pytest

from drivers.nav350.cola import make_framer
from drivers.nav350.fake import FakeNav350
from drivers.nav350.scanfeed import WorldFeed
from drivers.nav350.telegrams import (
    Channel,
    Pose,
    PoseData,
    PoseOpt,
    build_sfa,
    build_values,
    parse,
    read_pose_data,
    write_pose_data,
)
from tests.golden import nav350 as g

B_FRAMES = ["LOGIN_B", "LOGIN_WRONG_B", "LOGIN_OK_B", "LOGIN_REFUSED_B", "SFA_B", "POSE_DATA_B"]


@pytest.mark.parametrize("name", B_FRAMES)
def test_golden_cola_b_frames_are_self_consistent(name):
    """Magic, length and XOR of the hand-written frames, by plain arithmetic."""
    frame, payload = getattr(g, name), getattr(g, name + "_PAYLOAD")
    assert frame[:4] == b"\x02\x02\x02\x02"
    assert int.from_bytes(frame[4:8], "big") == len(payload) and frame[8:-1] == payload
    assert frame[-1] == reduce(lambda a, b: a ^ b, payload, 0)


def unframe(framing: str, frame: bytes) -> bytes:
    (payload,) = make_framer(framing).feed(frame)
    return payload


GOLDEN_POSE = PoseData(
    version=1,
    error_code=0,
    wait=1,
    mask=2,
    pose=Pose(-1000, 2500, 90000, PoseOpt(0, 123456, 5, 1, 0, 3)),
    channels=[Channel("DIST1", 0, 250, 123400, np.array([1000, 0, 65535], dtype=np.uint32))],
)


@pytest.mark.parametrize(
    ("framing", "frame"), [("cola-a", g.POSE_DATA_A), ("cola-b", g.POSE_DATA_B)]
)
def test_golden_pose_answer_parses_to_the_documented_fields(framing, frame):
    tel = parse(unframe(framing, frame), framing)
    assert (tel.kind, tel.name) == ("sAN", "mNPOSGetData")
    d = read_pose_data(tel)
    assert (d.version, d.error_code, d.wait, d.mask) == (1, 0, 1, 2)
    assert d.pose is not None and (d.pose.x_mm, d.pose.y_mm, d.pose.phi_mdeg) == (
        -1000,
        2500,
        90000,
    )
    assert d.pose.opt == PoseOpt(0, 123456, 5, 1, 0, 3)
    assert d.reflector_filter is None and d.reflectors == [] and d.remission is None
    (ch,) = d.channels
    assert (ch.name, ch.scale, ch.offset) == ("DIST1", 1.0, 0.0)
    assert (ch.start_angle_mdeg, ch.angle_res_mdeg, ch.timestamp_ms) == (0, 250, 123400)
    assert ch.values.tolist() == [1000, 0, 65535]


@pytest.mark.parametrize(
    ("framing", "frame"), [("cola-a", g.POSE_DATA_A), ("cola-b", g.POSE_DATA_B)]
)
def test_writer_produces_the_golden_pose_answer(framing, frame):
    assert make_framer(framing).encode(write_pose_data(framing, GOLDEN_POSE)) == frame


LOGIN = [
    ("cola-a", g.LOGIN_A, g.LOGIN_WRONG_A, g.LOGIN_OK_A, g.LOGIN_REFUSED_A, g.SFA_A),
    ("cola-b", g.LOGIN_B, g.LOGIN_WRONG_B, g.LOGIN_OK_B, g.LOGIN_REFUSED_B, g.SFA_B),
]
PARAMS = ("framing", "login", "wrong", "ok", "refused", "sfa")


@pytest.mark.parametrize(PARAMS, LOGIN)
def test_login_and_sfa_parse_and_write_as_documented(framing, login, wrong, ok, refused, sfa):
    enc = make_framer(framing).encode
    for frame, password in ((login, 0xF4724744), (wrong, 0)):
        req = parse(unframe(framing, frame), framing)
        assert (req.kind, req.name, req.values()) == ("sMN", "SetAccessMode", (3, password))
        assert enc(build_values(framing, "sMN", "SetAccessMode", 3, password)) == frame
    for frame, value in ((ok, 1), (refused, 0)):
        tel = parse(unframe(framing, frame), framing)
        assert (tel.kind, tel.name, tel.values()) == ("sAN", "SetAccessMode", (value,))
        assert enc(build_values(framing, "sAN", "SetAccessMode", value)) == frame
    tel = parse(unframe(framing, sfa), framing)
    assert (tel.kind, tel.sfa_code) == ("sFA", 1)
    assert enc(build_sfa(framing, 1)) == sfa


def _exchange(port: int, request: bytes, size: int) -> bytes:
    """Send one raw frame to the fake; the first ``size`` bytes it answers (or fewer)."""
    with socket.create_connection(("127.0.0.1", port), timeout=2.0) as sock:
        sock.sendall(request)
        got = b""
        while len(got) < size:
            chunk = sock.recv(4096)
            if not chunk:
                break
            got += chunk
        return got


@pytest.mark.parametrize(PARAMS, LOGIN)
def test_fake_answers_with_the_golden_bytes(framing, login, wrong, ok, refused, sfa):
    """The fake on a loopback socket: login accepted, a wrong password refused, a poll
    before login answered sFA 1, each byte for byte."""
    poll = make_framer(framing).encode(build_values(framing, "sMN", "mNPOSGetData", 1, 2))
    with FakeNav350(WorldFeed(), framing=framing) as fake:
        for request, answer in ((login, ok), (wrong, refused), (poll, sfa)):
            assert _exchange(fake.port, request, len(answer)) == answer
