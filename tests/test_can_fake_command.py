"""`selfcal fake-can`: bad input is refused clearly; a candump log replays over socketcand."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pytest

from agent.commands import fake_can
from drivers.can.config import CanConfig
from drivers.can.source import CanJointSource
from tests.processes import fake_can as fake_can_process
from tests.timing import collect

ROOT = Path(__file__).resolve().parents[1]
TICK = 2 * np.pi / 163840


def _candump_line(t: float, can_id: int, data: bytes) -> str:
    return f"({t:.6f}) can0 {can_id:03X}#{data.hex().upper()}\n"


# 25 samples: the int32 counter steps one tick a sample across its end; steering 0, 1, 2 deg...
CANDUMP = "".join(
    _candump_line(1.7e9 + k * 0.04, 0x181, (2**31 - 3 + k).to_bytes(4, "little") + bytes(4))
    + _candump_line(1.7e9 + k * 0.04 + 5e-4, 0x182, (k * 100).to_bytes(2, "little") + bytes(2))
    for k in range(25)
)


def _parse(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    fake_can.register(parser.add_subparsers(dest="command"))
    return parser.parse_args(["fake-can", *argv])


@pytest.mark.parametrize(
    ("argv", "text"),
    [
        ([], "--log and/or --candump"),
        (["--log", "/nonexistent.mcap"], "nonexistent.mcap"),
        (["--candump", "/nonexistent.log"], "nonexistent.log"),
        (["--candump", "x.log", "--speed", "0"], "--speed"),
        (["--log", "x.mcap", "--joints", "one"], "--joints"),
    ],
)
def test_bad_input_exits_2_naming_it(
    argv: list[str], text: str, capsys: pytest.CaptureFixture[str]
) -> None:
    args = _parse(argv)
    assert args.func(args) == 2
    assert text in capsys.readouterr().err


def test_candump_replay_in_its_own_process(tmp_path: Path) -> None:
    path = tmp_path / "robot.log"
    path.write_text(CANDUMP)
    with fake_can_process("--candump", str(path), "--speed", "5") as (proc, port):
        config = CanConfig().with_bus(interface="socketcand", host="127.0.0.1", port=port)
        src = CanJointSource(config, ("front_wheel", "steering"))
        src.start()
        try:
            got = [m for m in collect(src, "/joint_states", 25, timeout=60.0)  # generous
                   if m.topic == "/joint_states"]
            stats = src.stats()
        finally:
            src.stop()
        assert proc.wait(timeout=10) == 0
    pos = np.array([m.message["position"] for m in got])
    assert len(got) == 25 and stats["wraps"] == 1
    np.testing.assert_allclose(pos[:, 0] - pos[0, 0], np.arange(25) * TICK, atol=1e-12)
    np.testing.assert_allclose(np.degrees(pos[:, 1]), np.arange(25) * 1.0, atol=1e-9)
