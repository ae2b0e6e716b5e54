"""The agent's state directory: calibration history, the calibration in force, its exports.

Layout (the agent issue's contract):
- ``history/<id>.json``: one file per calibration attempt (the result JSON of
  ``selfcal calibrate`` plus ``id``, ``accepted``, ``reasons``, ``trigger``, ``window``,
  ``logs``, ``created``);
- ``current.json``: the accepted calibration in force (same shape), absent until one is;
- ``calibration.toml`` (the robot file's own ``[initial]`` keys and units) and
  ``calibration.yaml`` (ROS 2 parameters) for the calibration in force.
Every file is written atomically (temporary file, fsync, rename), so a crash leaves the
old file or the new one, never half of one. A corrupt file is reported, never fatal.
"""

from __future__ import annotations

import json
import logging
import os
import secrets
import tomllib
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any

from agent.exports import calibration_toml, degree_keys, ros_params_yaml
from agent.outputs import atomic_write
from agent.times import iso, parse_iso, utc_now
from contract.jsonsafe import finite_number, json_ready
from contract.robotfile import RobotFile

log = logging.getLogger(__name__)



def _no_constant(constant: str) -> Any:
    raise ValueError(f"{constant} is not JSON")


def new_id(now: datetime | None = None) -> str:
    """A sortable, unique calibration id: UTC time plus a random suffix."""
    now = now or utc_now()
    return f"{now.strftime('%Y%m%dT%H%M%S')}Z-{secrets.token_hex(3)}"


@dataclass
class LoadProblem:
    """A state file that could not be used at start-up, and why."""

    path: Path
    reason: str


class StateStore:
    """History, current calibration and exports under one state directory."""

    def __init__(self, state_dir: Path, spec: RobotFile) -> None:
        self.dir = Path(state_dir)
        self.history_dir = self.dir / "history"
        self.spec = spec
        self.history_dir.mkdir(parents=True, exist_ok=True)
        self.problems: list[LoadProblem] = []
        self.current: dict[str, Any] | None = self._load_current()

    # ---------------------------------------------------------------- reading

    def _read_json(self, path: Path) -> dict[str, Any] | None:
        """A state file's object; None (and a problem noted) where it is not strict JSON:
        the agent writes no NaN, so one there is damage or a hand edit."""
        try:
            data = json.loads(path.read_text(encoding="utf-8"), parse_constant=_no_constant)
        except FileNotFoundError:
            return None
        except (OSError, ValueError, RecursionError) as exc:  # ValueError: JSON, UTF-8, NaN
            self.problems.append(LoadProblem(path, f"unreadable ({exc})"))
            log.error("%s is unreadable (%s); ignoring it", path, exc)
            return None
        if not isinstance(data, dict):
            self.problems.append(LoadProblem(path, "not a JSON object"))
            return None
        return data

    def _load_current(self) -> dict[str, Any] | None:
        path = self.dir / "current.json"
        data = self._read_json(path)
        if data is None:
            return None
        params = data.get("parameters")
        missing = [n for n in self.spec.initial if not isinstance(params, dict) or n not in params]
        bad = [
            n for n in self.spec.initial
            if isinstance(params, dict) and n in params and not finite_number(params[n])
        ]
        if missing or bad or data.get("robot") not in (None, self.spec.robot_id):
            reason = (
                f"does not fit robot {self.spec.robot_id!r} (model {self.spec.model}): "
                f"missing {missing}, not finite numbers {bad}"
            )
            self.problems.append(LoadProblem(path, reason))
            log.error("%s %s; starting from the robot file's initial values", path, reason)
            return None
        return data

    def initial(self) -> dict[str, float]:
        """Where the next calibration starts: the calibration in force, else the robot file."""
        if self.current is None:
            return dict(self.spec.initial)
        params = self.current["parameters"]
        return {n: float(params.get(n, v)) for n, v in self.spec.initial.items()}

    def entry(self, entry_id: str) -> dict[str, Any] | None:
        if not entry_id or "/" in entry_id or entry_id.startswith("."):
            return None
        return self._read_json(self.history_dir / f"{entry_id}.json")

    def history(
        self, limit: int | None = None, since: datetime | None = None
    ) -> list[dict[str, Any]]:
        """Past attempts, newest first; ``since`` keeps those created at or after it."""
        out: list[dict[str, Any]] = []
        for path in sorted(self.history_dir.glob("*.json"), reverse=True):
            data = self._read_json(path)
            if data is None:
                continue
            if since is not None:
                try:
                    if parse_iso(str(data.get("created", ""))) < since:
                        continue
                except ValueError:
                    continue
            out.append(data)
            if limit is not None and len(out) >= limit:
                break
        return out

    # ---------------------------------------------------------------- writing

    def _degree_keys(self) -> set[str] | None:
        """The angles the robot file writes in degrees, so the TOML can be fed back as is."""
        path = getattr(self.spec, "path", None)
        if not isinstance(path, str | os.PathLike):  # no robot file (None): nothing to copy
            return None
        try:
            return degree_keys(tomllib.loads(Path(path).read_text(encoding="utf-8")))
        except (TypeError, OSError, ValueError):
            return None

    def record(self, entry: dict[str, Any]) -> Path:
        """Write one history entry (it must carry ``id``)."""
        path = self.history_dir / f"{entry['id']}.json"
        atomic_write(path, json.dumps(json_ready(entry), indent=2, allow_nan=False) + "\n")
        return path

    def apply(self, entry: dict[str, Any], by: str) -> None:
        """Put an accepted entry in force: current.json and both exports, then note it."""
        if not entry.get("accepted"):
            raise ValueError(f"calibration {entry.get('id')} was not accepted")
        applied = {"at": iso(utc_now()), "by": by}
        current = {**entry, "applied": applied}
        params = {n: float(entry["parameters"][n]) for n in self.spec.initial}
        toml = calibration_toml(params, self.spec, self._degree_keys())
        atomic_write(self.dir / "calibration.toml", toml)
        atomic_write(self.dir / "calibration.yaml", ros_params_yaml(params))
        atomic_write(
            self.dir / "current.json", json.dumps(current, indent=2, allow_nan=False) + "\n"
        )
        history = dict(entry)
        history["applied"] = [*entry.get("applied", []), applied] if isinstance(
            entry.get("applied"), list
        ) else [applied]
        self.record(history)
        self.current = current
