"""Where calibration time goes, measured on ``calib.calibrate.calibrate`` itself.

The engine reports progress once per scan match ("match", done, total) and during the
solve ("optimise", ...). Timestamps of those calls split a calibration into phases without
copying its internals: before a match phase's first callback the key scans are deskewed
(minus that one match); between a phase's last match and the next phase (or the end) the
optimiser runs. A refining engine (deskew + match again after a first solve) shows two
match phases; the second's deskew is taken to cost what the first's did (the same scans),
the rest of the gap before it is optimisation.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from agent.robotfile import load_robot
from calib.calibrate import Settings, calibrate
from contract.log import read_log


class StageClock:
    """Progress callback that records (time, stage, done, total)."""

    def __init__(self) -> None:
        self.marks: list[tuple[float, str, int, int]] = []

    def __call__(self, stage: str, done: int, total: int) -> None:
        self.marks.append((time.perf_counter(), stage, done, total))

    def split(self, start: float, end: float) -> dict[str, float]:
        """Seconds of deskew, matching and optimisation between start and end."""
        deskew = match = 0.0
        matches = [m for m in self.marks if m[1] == "match"]
        phases: list[list[float]] = []
        for t, _, done, _ in matches:
            if done == 1 or not phases:
                phases.append([])
            phases[-1].append(t)
        first_lead = 0.0
        for k, ts in enumerate(phases):
            per = (ts[-1] - ts[0]) / (len(ts) - 1) if len(ts) > 1 else 0.0
            if k == 0:  # the first phase's lead: key instants + deskew of every key scan
                first_lead = max(ts[0] - start - per, 0.0)
            deskew += first_lead  # a later phase deskews the same scans again
            match += ts[-1] - ts[0] + per
        # Everything outside deskew and matching is the solve (and the covariance).
        optimise = (end - start) - deskew - match
        return {"deskew_s": deskew, "match_s": match, "optimise_s": optimise}


def timed_calibration(
    log_path: Path, robot_path: Path, settings: Settings | None = None, keep: list | None = None
) -> dict:
    """Seconds per stage, evaluations and seconds per evaluation of one calibration.

    ``keep``, if given, receives the RobotFile and the Result.
    """
    clock = time.perf_counter
    start = clock()
    spec = load_robot(robot_path)
    log = read_log(
        log_path,
        joint_names=spec.joint_names(),
        joints_topic=spec.topics.joints,
        scan_topic=spec.topics.scan,
        pose_topic=spec.topics.laser_pose,
    )
    t_read = clock()
    stages = StageClock()
    result = calibrate(log, spec, settings or Settings(), stages)
    t_end = clock()
    split = stages.split(t_read, t_end)
    if keep is not None:
        keep += [spec, result]
    matches = sum(1 for m in stages.marks if m[1] == "match")
    return {
        "read_s": t_read - start,
        **split,
        "calibrate_s": t_end - t_read,
        "total_s": t_end - start,
        "evaluations": result.evaluations,
        "per_evaluation_s": split["optimise_s"] / max(result.evaluations, 1),
        "matches": matches,
        "pairs": result.pairs,
        "rejected_pairs": result.rejected_pairs,
        "scans": 0 if log.scans is None else len(log.scans.stamps_ns),
        "joint_samples": len(log.joints.stamps_ns),
        "duration_s": float(np.ptp(log.joints.stamps_ns) * 1e-9),
    }
