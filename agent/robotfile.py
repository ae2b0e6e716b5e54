"""The whole robot file, composed: the contract's sections and each driver's own.

``[can]`` is read by the CAN driver's model, ``[nav350]`` by the NAV350 driver's; the
contract checks the rest. Every caller that loads a robot file for the robot loads it here.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from contract.robotfile import RobotFile, RobotFileError, SectionReader
from contract.robotfile import load_robot as _load
from contract.robotfile import parse_robot as _parse
from drivers.can.section import check_can
from drivers.nav350.config import check_nav350

READERS: dict[str, SectionReader] = {"can": check_can, "nav350": check_nav350}

__all__ = ["READERS", "RobotFileError", "RobotFile", "load_robot", "parse_robot"]


def load_robot(path: str | Path) -> RobotFile:
    """Read and validate a robot file, every section; RobotFileError names each bad key."""
    return _load(path, READERS)


def parse_robot(doc: dict[str, Any], base_dir: str | Path | None = None) -> RobotFile:
    """Validate a parsed TOML document, every section (paths against ``base_dir``)."""
    return _parse(doc, base_dir, READERS)
