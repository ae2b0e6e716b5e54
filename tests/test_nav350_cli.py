"""`selfcal fake-nav350` as its own process: serves the protocol, stops on SIGTERM, and
rejects bad input with exit code 2."""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

import numpy as np

from drivers.nav350.client import Nav350Client
from drivers.nav350.config import Nav350Config
from tests.processes import read_line

ROOT = Path(__file__).resolve().parents[1]


def test_fake_process_serves_a_driver_and_stops_on_sigterm(sample_data):
    cmd = [
        sys.executable,
        "-m",
        "agent.cli",
        "fake-nav350",
        "--port",
        "0",
        "--framing",
        "cola-b",
        "--log",
        str(sample_data / "sample_tricycle.mcap"),
        "--rate",
        "16",
    ]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, text=True)
    try:
        line = read_line(proc)
        scans = len(np.load(sample_data / "sample_tricycle.truth_traj.npz")["scan_stamp_ns"])
        assert "listening on 127.0.0.1:" in line and f"{scans} scans" in line
        port = int(line.split("127.0.0.1:")[1].split()[0])
        client = Nav350Client(
            Nav350Config(host="127.0.0.1", port=port, framing="cola-b", scan_rate=16.0)
        )
        got = []
        for scan in client.scans():
            got.append(scan)
            if len(got) == 3:  # answers already held for stamping may still come: stop here
                client.stop()
                break
        assert len(got) == 3 and got[0].ranges.shape == (1440,)
        # Three scans take three answers, or more while the clock holds the first ones until
        # it settles: the fake must have sent exactly the answers the client received.
        answers = client.stats()["answers"]
        assert answers >= 3, client.stats()
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=5)
        assert proc.returncode == 0
        assert "fake NAV350 stopped" in out and f"'answers': {answers}" in out, out
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_bad_input_exits_2(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "agent.commands.fake_nav350", "--log", str(tmp_path / "no.mcap")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert r.returncode == 2 and "bad input" in r.stderr and "no such file" in r.stderr
