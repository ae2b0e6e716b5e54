"""One step at a time through a NAV350 session, for ``selfcal doctor``: connect, log in,
set the data formats, switch to navigation, poll; each step's answer and how long it took.

The driver's own link (``Nav350Client``: its framing, TCP_NODELAY and QUICKACK, reply
timeouts), without its reconnect loop, so each failure is reported where it happens.
"""

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass

from drivers.nav350.client import Nav350Client, Nav350Error, _Link
from drivers.nav350.config import Nav350Config
from drivers.nav350.telegrams import (
    MODE_NAVIGATION,
    MODE_STANDBY,
    PoseData,
    TelegramError,
    build_values,
    read_pose_data,
)

__all__ = ["Answer", "Nav350Error", "Nav350Probe"]


@dataclass(frozen=True)
class Answer:
    """One ``mNPOSGetData`` answer: its data, when it arrived (host ns) and the round trip."""

    data: PoseData
    host_ns: int
    round_trip_s: float


class Nav350Probe:
    """``connect()``, ``login()``, ``formats()``, ``navigation()``, ``poll()``, ``close()``;
    each raises a ``Nav350Error`` (the driver's) with a worded reason."""

    def __init__(self, cfg: Nav350Config) -> None:
        self.cfg = cfg
        self.client = Nav350Client(cfg)
        self.link: _Link | None = None

    def _ask(self, kind: str, name: str, *values: int) -> tuple[int, ...]:
        assert self.link is not None
        return self.client._request(
            self.link, kind, name, *values, timeout=self.cfg.startup_timeout
        )

    def connect(self) -> float:
        """Open the TCP connection; seconds it took."""
        t = time.monotonic()
        self.link = self.client._connect()
        return time.monotonic() - t

    def login(self) -> bool:
        """SetAccessMode with the configured level and password: accepted or not."""
        (ok,) = self._ask("sMN", "SetAccessMode", self.cfg.access_level, self.cfg.password)
        return ok == 1

    def formats(self) -> None:
        """Standby, the layer and the data formats the driver sets."""
        self.mode(MODE_STANDBY)
        self._ask("sWN", "NEVACurrLayer", self.cfg.layer)
        self._ask("sWN", "NLMDLandmarkDataFormat", 0, 1, 1)
        self._ask("sWN", "NAVScanDataFormat", 1, 1)
        self._ask("sWN", "NPOSPoseDataFormat", 1, 1)

    def mode(self, mode: int) -> tuple[int, int]:
        """mNEVAChangeState: (error code, the mode now)."""
        err, new = self._ask("sMN", "mNEVAChangeState", mode)
        return err, new

    def navigation(self) -> tuple[int, int]:
        return self.mode(MODE_NAVIGATION)

    def poll(self, wait: int = 1) -> Answer:
        """One ``mNPOSGetData`` (wait 1: the next new revolution; 0: at once)."""
        assert self.link is not None
        link = self.link
        sent = time.monotonic()
        link.send(build_values(self.cfg.framing, "sMN", "mNPOSGetData", wait, 2))
        tel = self.client._await_data(link, sent + self.cfg.reply_timeout)
        if tel is None or isinstance(tel, Exception):
            raise Nav350Error(f"mNPOSGetData: {tel or 'answer lost'}")
        try:
            data = read_pose_data(tel)
        except TelegramError as exc:
            raise Nav350Error(f"mNPOSGetData answer does not parse: {exc}") from exc
        return Answer(data, link.rx_ns, time.monotonic() - sent)

    def close(self) -> None:
        if self.link is not None:
            with contextlib.suppress(Nav350Error):
                self.mode(MODE_STANDBY)
            self.link.close()
            self.link = None
