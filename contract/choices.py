"""Names the command line offers before anything heavy is imported (``selfcal --help``)."""

from __future__ import annotations

import typing

# [calibration] pairing strategies, the first the default (calib.pairs implements them).
PairingName = typing.Literal["consecutive", "first", "mixed"]
PAIRINGS: tuple[str, ...] = typing.get_args(PairingName)

# s at rest at each stop of the stop-and-go calibration manoeuvre (``selfcal manoeuvre
# --stops``): longer than the time_offset box, shorter than the detector's max_pause.
STOP_PAUSE = 1.0
