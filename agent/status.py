"""The progress part of the agent's status: the job, the request waiting, or the manoeuvre."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

from agent.states import AgentState, Phase
from contract.jsonsafe import finite_number

if TYPE_CHECKING:
    from agent.daemon import Agent


def job_progress(agent: Agent) -> dict[str, Any] | None:
    """What the agent is working on, for the status: the calibration running (its stage and
    fraction), a job waiting for its data, the manoeuvre under way, or the last outcome
    while it is shown; None when idle."""
    progress: dict[str, Any] | None = None
    if agent.worker is not None:
        work = agent.worker.progress() or {}
        done, total = work.get("done"), work.get("total")
        if not (finite_number(done) and finite_number(total)):  # none yet, or damaged
            done = total = None
        progress = {
            "job": agent.worker.job.id,
            "action": "calibrate",
            "phase": Phase.CALIBRATING,
            "fraction": done / total if done is not None and total else None,
            "message": f"{str(work.get('stage', 'starting'))[:80]} {done or 0}/{total or '?'}",
        }
    elif agent.pending is not None:
        progress = {
            "job": agent.pending.job_id,
            "action": "calibrate",
            "phase": Phase.WAITING,
            "message": "waiting for the window's data to be on disk",
        }
    elif agent.state == AgentState.MANOEUVRE or agent.armed:
        manoeuvre = agent.detector.progress
        progress = {
            "job": agent.armed[0] if agent.armed else None,
            "action": "manoeuvre",
            **manoeuvre,
            "message": f"turn {manoeuvre.get('turn_rad', 0.0):.1f} rad, "
            f"travel {manoeuvre.get('travel_m', 0.0):.1f} m",
        }
    elif agent.last_outcome is not None and time.monotonic() < agent.outcome_until:
        progress = dict(agent.last_outcome)
    return progress
