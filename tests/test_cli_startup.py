"""`selfcal --help` and a command's --help import none of the heavy modules (fast start).

A behaviour test, not a timing test: every command module is imported to build the
parser, so each must import numpy, scipy, KISS-ICP, matplotlib, zenoh, the engine and the
drivers inside the function that runs it.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
HEAVY = (
    "numpy", "scipy", "kiss_icp", "matplotlib", "zenoh", "mcap", "nlopt", "can", "calib",
    "pydantic",
)

PROBE = """
import json, sys
from agent.cli import main
try:
    main(sys.argv[1:])
except SystemExit:
    pass
print(json.dumps(sorted({m.split(".")[0] for m in sys.modules})))
"""


@pytest.mark.parametrize("argv", [["--help"], ["trigger", "--help"], ["calibrate", "--help"]])
def test_help_imports_no_heavy_module(argv):
    out = subprocess.run(
        [sys.executable, "-c", PROBE, *argv], cwd=REPO, capture_output=True, text=True, check=True,
        timeout=120,
    )
    loaded = set(json.loads(out.stdout.strip().splitlines()[-1]))
    heavy = sorted(loaded & set(HEAVY))
    assert not heavy, f"selfcal {' '.join(argv)} imported {heavy}"
