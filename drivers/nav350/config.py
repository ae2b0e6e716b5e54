"""The ``[nav350]`` section of the robot file as a Nav350Config (validated at load time).

Keys: ``host`` (required), ``port`` (2111 for cola-a, 2112 for cola-b), ``framing``
("cola-a" or "cola-b"), ``access_level`` (3) and ``password`` (8 hex digits, "F4724744"),
``layer``, ``frame_id`` ("laser"), ``pose_frame_id`` ("map"), ``connect_timeout``,
``reply_timeout``, ``startup_timeout``, ``backoff_max`` (s), ``scan_rate`` (Hz),
``range_min``/``range_max`` (m). The model and its checks live in the contract
(``contract.sections``, ``contract.robotcheck``); this module keeps the driver's names.
"""

from __future__ import annotations

from typing import Any

from contract.robotfile import RobotFileError
from contract.sections import DEFAULT_PASSWORD, DEFAULT_PORTS, Nav350Config

Nav350ConfigError = RobotFileError  # one error type for every robot-file problem

__all__ = ["DEFAULT_PASSWORD", "DEFAULT_PORTS", "Nav350Config", "Nav350ConfigError",
           "config_from_table"]


def config_from_table(table: dict[str, Any]) -> Nav350Config:
    """Validate a raw ``[nav350]`` table (as parsed from TOML) into a Nav350Config."""
    from contract.robotcheck import check_nav350

    config, problems = check_nav350(table)
    if config is None:
        raise Nav350ConfigError("\n".join(problems), list(problems))
    return config
