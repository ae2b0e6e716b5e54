"""One pass of the pipeline's two jobs: the laser's motion for each pair of key instants
(scan matching or a pose stream), and the solve over the usable pairs; what was dropped."""

from __future__ import annotations

import numpy as np

from calib.cost import PairCost
from calib.errors import InsufficientData
from calib.motions import LaserMotions, pose_stream_motions, scan_motions
from calib.odometry import Odometry
from calib.pairs import make_pairs
from calib.settings import Progress, Settings
from calib.solve import Box, Optimiser, Solution
from contract.arrays import LogData
from contract.result import DropReason


def laser_motions(
    log: LogData,
    odometry: Odometry,
    t0: int,
    keys: np.ndarray,
    key_times: np.ndarray,
    params: dict[str, float],
    settings: Settings,
    progress: Progress | None = None,
    groups: np.ndarray | None = None,
    previous: LaserMotions | None = None,
    polished_again: bool = False,
    keep_points: bool = False,
    pairs: np.ndarray | None = None,
) -> LaserMotions:
    """The laser's motion for each pair of key instants (scans deskewed with p); with
    ``groups`` (the log segment of each key), no pair spans two segments; with
    ``previous`` (earlier matches of pairs of the same keys), each of its pairs is polished
    again from it and any other from odometry (calib.motions.POLISH);
    ``polished_again``: a later pass will polish these matches again (fewer iterations);
    ``keep_points``: keep the key scans' deskewed points (``LaserMotions.key_points``);
    ``pairs``: these pairs (P, 2) into ``keys`` only, not every pair of the pairing."""
    if pairs is None:
        pairs = make_pairs(len(keys), settings.pairing, groups)
    if log.scans is not None:
        return scan_motions(
            log.scans,
            keys,
            key_times,
            pairs,
            odometry,
            t0,
            params,
            settings.match,
            settings.deskew,
            progress,
            previous,
            polished_again,
            keep_points,
        )
    if log.poses is None:
        raise InsufficientData("the log has neither scans nor laser poses")
    return pose_stream_motions(log.poses, keys, key_times, pairs)


def solve_pairs(
    motions: LaserMotions,
    odometry: Odometry,
    box: Box,
    settings: Settings,
    progress: Progress | None,
    start: np.ndarray | None = None,
) -> tuple[PairCost, Solution]:
    """The cost of the usable pairs and the optimiser's solution (from ``start``, if given)."""
    good = motions.ok
    if int(good.sum()) < settings.min_pairs:
        raise InsufficientData(
            f"only {int(good.sum())} usable pairs (need {settings.min_pairs}); "
            f"{len(good) - int(good.sum())} scan matches were rejected: drive longer"
        )
    information = None
    if settings.match.weigh_matches and motions.information is not None:
        information = motions.information[good]
        if not np.all(np.trace(information, axis1=1, axis2=2) > 0):
            information = None  # a match without a polish: every pair alike
    cost = PairCost(
        odometry,
        motions.key_times,
        motions.pairs[good],
        motions.motion[good],
        use_heading=settings.use_heading,
        match_information=information,
    )
    solve_progress = (lambda done, total: progress("optimise", done, total)) if progress else None
    return cost, Optimiser(cost, box, settings.solve).run(solve_progress, start)


def dropped(motions: LaserMotions, inliers: np.ndarray, across_gaps: int) -> dict[str, int]:
    """Pairs not used, by reason: not made across a gap in the log, rejected by the scan
    match (too few points, overlap, rmse), trimmed by the solver as outliers."""
    out = dict.fromkeys(DropReason, 0)
    out[DropReason.ACROSS_GAP] = across_gaps
    for reason in motions.rejections:
        out[reason] += 1
    out[DropReason.OUTLIER] = int(motions.ok.sum() - inliers.sum())
    return {str(k): v for k, v in out.items()}
