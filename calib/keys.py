"""Key instants: where along the log pairs are matched, every ``segment_length`` m or
``segment_angle`` rad of odometry, within each gap-free segment of the log."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.errors import InsufficientData
from calib.odometry import Odometry
from calib.pairs import STILL_ROTATION, STILL_TRAVEL, key_instants, split_at_gaps
from contract.arrays import LogData
from contract.params import joint_clock

# A candidate is at rest when the odometry stays put over the time offset's box about it and
# this many seconds either side: at rest whatever the offset within its bounds.
STILL_S = 0.1


def seconds(stamps_ns: np.ndarray, t0: int) -> np.ndarray:
    return (stamps_ns - t0).astype(np.float64) * 1e-9


def candidates(log: LogData, t0: int) -> np.ndarray:
    """Laser-clock times (s) of every scan's middle beam, or of every laser pose."""
    if log.scans is not None:
        n_beams = log.scans.ranges.shape[1]
        mid = 0.5 * (n_beams - 1) * log.scans.time_increment
        return seconds(log.scans.stamps_ns, t0) + mid
    if log.poses is not None:
        return seconds(log.poses.stamps_ns, t0)
    raise InsufficientData("the log has neither scans nor laser poses")


@dataclass(frozen=True)
class KeySet:
    """Key instants: scan/pose indices, laser-clock times (s), the log segment of each
    (segments are split at gaps; no pair spans two), and the consecutive pairs that a gap
    suppressed."""

    keys: np.ndarray
    times: np.ndarray
    groups: np.ndarray
    across_gaps: int
    segment_length: float
    segment_angle: float


def key_set(
    log: LogData,
    odometry: Odometry,
    t0: int,
    params: dict[str, float],
    segment_length: float,
    segment_angle: float,
    gap_factor: float = 5.0,
    margin: float = 0.0,
) -> KeySet:
    """Key instants every ``segment_length`` m or ``segment_angle`` rad within each gap-free
    segment of the log, and where the robot moves off from rest or comes to rest
    (calib.pairs.key_instants; at rest: still over the offset's box and STILL_S about it).
    A scan whose joint-clock time lies within ``margin`` s (the time offset's search
    half-width) of a joint segment's ends, or in a gap, is no candidate: its odometry
    would be interpolated across the gap."""
    found = candidates(log, t0)
    t_joint = joint_clock(found, params)
    times = odometry.times
    joint_seg = split_at_gaps(times, gap_factor)
    scan_seg = split_at_gaps(found, gap_factor)
    numbers = np.arange(joint_seg[-1] + 1)
    starts = times[np.searchsorted(joint_seg, numbers, side="left")]
    ends = times[np.searchsorted(joint_seg, numbers, side="right") - 1]
    k = np.clip(np.searchsorted(times, t_joint, side="right") - 1, 0, len(times) - 1)
    seg = joint_seg[k]
    inside = (t_joint - margin >= starts[seg]) & (t_joint + margin <= ends[seg])
    idx = np.flatnonzero(inside)
    if len(idx) < 2:
        raise InsufficientData("scans/poses and joint states do not overlap in time")
    group = (seg * (scan_seg[-1] + 1) + scan_seg)[idx]  # non-decreasing
    dist, rot = odometry.travel(params)
    travel = np.interp(t_joint[idx], times, dist)
    rotation = np.interp(t_joint[idx], times, rot)
    lo, hi = t_joint[idx] - margin - STILL_S, t_joint[idx] + margin + STILL_S
    still = (np.interp(hi, times, dist) - np.interp(lo, times, dist) <= STILL_TRAVEL) & (
        np.interp(hi, times, rot) - np.interp(lo, times, rot) <= STILL_ROTATION
    )
    keys, groups = [], []
    for g in np.unique(group):
        sel = np.flatnonzero(group == g)
        chosen = sel[key_instants(
            travel[sel], rotation[sel], segment_length, segment_angle, still[sel]
        )]
        keys.append(idx[chosen])
        groups.append(np.full(len(chosen), g))
    keys_a, groups_a = np.concatenate(keys), np.concatenate(groups)
    return KeySet(
        keys_a,
        found[keys_a],
        groups_a,
        int(np.count_nonzero(np.diff(groups_a))),
        segment_length,
        segment_angle,
    )
