"""``STATE_DIR/watch/<id>.json``: every judged window, newest kept, oldest deleted.

An entry is the result JSON of ``selfcal calibrate`` (when the window was calibrated) plus
``id``, ``window`` (``start_ns``, ``end_ns``), ``in_force``, ``z``, ``verdict``,
``drifted``, ``reasons``, ``created``. Ids sort by time, so the newest are the last names.
Written atomically; at most ``keep`` files stay (retention, like the logs' disk budget).
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

from agent.jobs import json_object
from agent.outputs import atomic_write

log = logging.getLogger(__name__)


class WatchStore:
    """The judged windows under ``state_dir/watch``."""

    def __init__(self, state_dir: Path, keep: int) -> None:
        self.dir = Path(state_dir) / "watch"
        self.dir.mkdir(parents=True, exist_ok=True)
        self.keep = keep

    def _files(self) -> list[Path]:
        return sorted(self.dir.glob("*.json"))

    def record(self, entry: dict[str, Any]) -> Path:
        path = self.dir / f"{entry['id']}.json"
        atomic_write(path, json.dumps(entry, indent=2, allow_nan=False) + "\n")
        files = self._files()
        for old in files[: max(len(files) - self.keep, 0)]:
            old.unlink(missing_ok=True)
        return path

    def entry(self, entry_id: str) -> dict[str, Any] | None:
        if not entry_id or "/" in entry_id or entry_id.startswith("."):
            return None
        return json_object(self.dir / f"{entry_id}.json")

    def recent(self, limit: int | None = None) -> list[dict[str, Any]]:
        """Judged windows, newest first (unreadable files skipped)."""
        out: list[dict[str, Any]] = []
        for path in reversed(self._files()):
            try:
                data = json.loads(path.read_text(encoding="utf-8"))
            except (OSError, ValueError, RecursionError) as exc:
                log.warning("%s unreadable (%s); skipped", path, exc)
                continue
            if isinstance(data, dict):
                out.append(data)
            if limit is not None and len(out) >= limit:
                break
        return out
