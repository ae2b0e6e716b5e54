"""The daemon's settings: the robot file's validated ``[agent]`` table, command line applied."""

from __future__ import annotations

from pathlib import Path

from contract.robotfile import RobotFile
from contract.sections import AgentSection


def agent_settings(spec: RobotFile, state_dir: Path | None = None) -> AgentSection:
    """``spec.agent``; a ``--state-dir`` overrides the file's and, unless the file names a
    ``log_dir`` of its own, moves the logs with it."""
    a = spec.agent
    if state_dir is None:
        return a
    root = Path(state_dir).resolve()
    raw = spec.sections.get("agent", {})
    log_dir = a.log_dir if "log_dir" in raw else root / "logs"
    return a.model_copy(update={"state_dir": root, "log_dir": log_dir})
