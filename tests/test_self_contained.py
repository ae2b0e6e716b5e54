"""A clone of the repository alone tests itself: no tracked file reaches outside it for data."""

from __future__ import annotations

import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
# What a file outside the repository would be reached by (the folder a checkout may have
# beside it is no part of a user's clone).
OUTSIDE = ("../shared", "shared/data", '"shared"', "parents[2]")


def _tracked_files() -> list[Path]:
    done = subprocess.run(
        ["git", "ls-files", "-z"], cwd=REPO, capture_output=True, check=True, timeout=60
    )
    return [REPO / name for name in done.stdout.decode().split("\0") if name]


def test_no_tracked_file_reads_beside_the_repository():
    offenders = []
    for path in _tracked_files():
        if path.suffix not in (".py", ".md", ".toml", ".json5", ".service", ".conf", "") or (
            path == Path(__file__)
        ):
            continue
        text = path.read_text(encoding="utf-8", errors="replace")
        offenders += [f"{path.relative_to(REPO)}: {word}" for word in OUTSIDE if word in text]
    assert offenders == []


def test_the_real_logs_and_their_terms_are_carried():
    data = REPO / "tests" / "data"
    names = {p.name for p in data.iterdir()}
    for stem in ("censi_lstraight", "mines_rover"):
        assert {f"{stem}.mcap", f"{stem}.robot.toml"} <= names
    readme = " ".join((data / "README.md").read_text(encoding="utf-8").split())
    assert "LGPL-3.0" in readme and "IEEE Transactions on Robotics" in readme
