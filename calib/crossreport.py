"""The result's ``cross_laser_matching``: whether two lasers' scans matched against each
other were used, how many, why not, and each pair of lasers' relative pose with its sigma
(from the covariance, with or without the cross term)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from contract.params import LASER_POSE, laser_pose
from contract.se2 import relative, wrap

if TYPE_CHECKING:
    from calib.crossmatch import CrossPair
    from calib.solve import Box


def relative_pose(
    params: dict[str, float], a: str, b: str, box: Box, covariance: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Laser ``b``'s pose in laser ``a``'s frame (x, y in m, yaw in rad) and its 1-sigma,
    the covariance (of ``box.names``, SI) carried through by a numerical Jacobian."""
    names = [f"{laser}.{k}" for laser in (a, b) for k in LASER_POSE]

    def rel(q: dict[str, float]) -> np.ndarray:
        return relative(np.array(laser_pose(q, a)), np.array(laser_pose(q, b)))

    centre = rel(params)
    centre[2] = wrap(centre[2])
    index = {n: k for k, n in enumerate(box.names)}
    jac = np.zeros((3, len(box.names)))
    for n in names:
        if n not in index:  # held: no uncertainty
            continue
        step = 1e-6
        plus, minus = dict(params), dict(params)
        plus[n] += step
        minus[n] -= step
        jac[:, index[n]] = (rel(plus) - rel(minus)) / (2 * step)
    cov = np.asarray(covariance, dtype=float)
    if cov.shape != (len(box.names), len(box.names)):
        return centre, np.full(3, np.nan)
    return centre, np.sqrt(np.maximum(np.diag(jac @ cov @ jac.T), 0.0))


def cross_json(
    crosses: list[CrossPair], params: dict[str, float], box: Box, covariance: np.ndarray,
    used_lasers: set[str], noise: dict[str, tuple[float, float]],
) -> dict[str, Any]:
    """``cross_laser_matching``: used (any pair's term in the solve), pairs (the cross
    matches the solve kept), reason (why used or not, for people; ``why`` the same, as the
    first version of the key said), and per pair of lasers its counts, noise and relative
    pose."""
    rows = []
    for cp in crosses:
        m = cp.matches
        row: dict[str, Any] = {
            "a": cp.a,
            "b": cp.b,
            "used": not cp.left_out,
            "pairs": cp.agreeing if not cp.left_out else 0,
            "candidates": m.candidates if m else 0,
            "overlapping": m.overlapping if m else 0,
            "matched": m.usable if m else 0,
            "overlap_share": float(np.median(m.overlap)) if m and len(m.overlap) else 0.0,
            "reason": cp.left_out or (
                f"{cp.agreeing} of {m.usable if m else 0} matches of {cp.b}'s scans against "
                f"{cp.a}'s at the same instant in the solve"
            ),
            "noise": {"position": noise[cp.label][0], "heading": noise[cp.label][1]}
            if cp.label in noise else {"position": None, "heading": None},
        }
        if cp.a in used_lasers and cp.b in used_lasers:
            pose, sigma = relative_pose(params, cp.a, cp.b, box, covariance)
            row["relative_pose"] = dict(zip(("x", "y", "yaw"), pose.tolist(), strict=True))
            row["relative_sigma"] = dict(zip(("x", "y", "yaw"), sigma.tolist(), strict=True))
        rows.append(row)
    used = [r for r in rows if r["used"]]
    if used:
        reason = "; ".join(f"{r['a']}-{r['b']}: {r['reason']}" for r in used)
    else:
        reason = "; ".join(f"{r['a']}-{r['b']}: {r['reason']}" for r in rows)
    return {
        "used": bool(used),
        "pairs": int(sum(r["pairs"] for r in used)),
        "reason": reason,
        "why": reason,
        "lasers": rows,
    }
