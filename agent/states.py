"""The daemon's words as values: its states, what triggered a job, a job's phases, the
calibration worker's exit codes, and the CLI's exit codes.

StrEnums, so that JSON, events and logs read exactly as the plain strings did; no import
beyond the standard library (the commands use ``ExitCode`` at ``--help`` time).
"""

from __future__ import annotations

from enum import IntEnum, StrEnum


class AgentState(StrEnum):
    """What the daemon is doing (``selfcal status``, the ``state`` events)."""

    STARTING = "starting"
    WAITING_FOR_DATA = "waiting_for_data"
    RECORDING = "recording"
    MANOEUVRE = "manoeuvre"
    CALIBRATING = "calibrating"
    APPLIED = "applied"
    REJECTED = "rejected"
    FAULT = "fault"  # a driver down while the rest records
    STOPPING = "stopping"


class Trigger(StrEnum):
    """What started a calibration job (the history's ``trigger``, an apply's ``by``)."""

    MANOEUVRE = "manoeuvre"
    STARTUP = "startup"
    REQUEST = "request"
    DRIFT = "drift"  # a confirmed drift applied (the history's trigger)
    WATCH = "watch"  # a drift watch window's calibration (never a history entry)


class Phase(StrEnum):
    """Where a requested job stands (the ``phase`` of the progress a trigger follows)."""

    IDLE = "idle"
    MANOEUVRE = "manoeuvre"
    WAITING = "waiting"  # for the window's data to be on disk
    CALIBRATING = "calibrating"
    DONE = "done"
    REJECTED = "rejected"
    FAILED = "failed"
    CANCELLED = "cancelled"


class Verdict(StrEnum):
    """A calibration result's fate under the gates, as the CLI words it."""

    ACCEPTED = "accepted"
    REJECTED = "rejected"

    @classmethod
    def of(cls, entry: dict[str, object]) -> Verdict:
        return cls.ACCEPTED if entry.get("accepted") else cls.REJECTED


class WatchVerdict(StrEnum):
    """A drift watch window's judgement against the calibration in force."""

    CONSISTENT = "consistent"
    DRIFT = "drift"
    INSUFFICIENT = "insufficient"


def job_phase(accepted: bool, code: int) -> Phase:
    """A finished job's phase: done (accepted), cancelled, rejected by the gates (the
    worker succeeded) or failed (it did not)."""
    if accepted:
        return Phase.DONE
    if code == WorkerExit.CANCELLED:
        return Phase.CANCELLED
    return Phase.REJECTED if code == WorkerExit.OK else Phase.FAILED


class WorkerExit(IntEnum):
    """The calibration worker's exit code (CANCELLED: the daemon stopped it)."""

    CANCELLED = -1
    OK = 0
    BAD_INPUT = 2
    INSUFFICIENT = 3


class ExitCode(IntEnum):
    """``selfcal``'s exit codes, one meaning each (aliases name a command's own word)."""

    OK = 0
    REFUSED = 1  # trigger: the agent refused the request
    INTERNAL_ERROR = 1  # cli: an unexpected error (a bug)
    BAD_INPUT = 2  # a bad argument, robot file or log
    INSUFFICIENT = 3  # the data cannot calibrate / no manoeuvre found / no data recorded
    NOT_DETECTED = 3
    NO_DATA = 3
    OUTPUT = 4  # calibrate: an output file failed; trigger, watch: no answer
    NO_ANSWER = 4
