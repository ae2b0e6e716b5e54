"""Scan matching: scan -> deskewed 2D points, KISS-ICP pair registration, match quality."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from kiss_icp.pybind import kiss_icp_pybind as kiss  # without kiss_icp's config (pydantic)
from scipy.spatial import cKDTree

from calib.nearest import MovingNearest
from contract.result import DropReason
from contract.se2 import from_matrix, to_matrix, transform_points, wrap


@dataclass(frozen=True)
class MatchSettings:
    """KISS-ICP settings suited to 2D indoor scans with centimetre noise."""

    # KISS-ICP, coarse to fine: (voxel size, max correspondence distance, robust kernel)
    # per stage, to bring the odometry guess into the point-to-line polish's basin. The
    # stages only need to land within a centimetre or so, so they are cheap: a few target
    # points per voxel, the source thinned to a third of the voxel, 10 iterations; the
    # polish (every point, point-to-line) makes the match. Three stages of every point
    # (down to 2 cm voxels, 200 iterations) took about 24 ms of CPU a match, these 7 ms.
    stages: tuple[tuple[float, float, float], ...] = (
        (0.3, 1.0, 0.3),
        (0.1, 0.3, 0.1),
    )
    max_points_per_voxel: int = 50
    # Per stage: target points kept per voxel, and the voxel the source is thinned to
    # (0: every point); None: max_points_per_voxel and every point in every stage.
    stage_points_per_voxel: tuple[int, ...] | None = (5, 10)
    stage_source_voxel: tuple[float, ...] | None = (0.1, 0.03)
    # Point-to-line polish after KISS-ICP (0 iterations: off): point-to-point matching of
    # sampled walls carries a bias of a few tenths of a millimetre along the motion.
    line_iterations: int = 10
    line_neighbours: int = 6
    # Points within this many beams of a line end (a range cut, an occlusion edge, a jump
    # in range: wherever the next beam is missing or lands elsewhere) take no part in the
    # polish (0: all do). Their one-sided neighbourhoods and the ends moving with the view
    # pulled the 240-degree, 5.6 m matches short along the motion (docs/benchmarks.md).
    line_end_beams: int = 2
    # Symmetric point-to-line: each correspondence's normal is the mean of the target's and
    # the source's local normals, so neither scan's normal noise biases the match.
    line_symmetric: bool = True
    # The converged polish keeps a share (about 5 %) of its start's offset, and the cheap
    # KISS-ICP stages start it short along the motion: at 20 mm range noise the 240-degree
    # matches came out 0.04 % short. On, a polish from a guess is polished once more from
    # that guess reflected through its result, and the two are averaged: the share cancels
    # to first order (docs/benchmarks.md, "Thirteenth round").
    line_reflect: bool = True
    # The polish stops once a step moves the pose less than this (m; its heading a tenth
    # of it in rad), or after its iterations. 1e-7 before the converging refining pass.
    line_stop: float = 1e-5
    line_max_distance: float = 0.05
    # The correspondence distance grows to this many robust sigmas (1.4826 MAD) of the
    # current residuals, up to line_max_reach (0: fixed at line_max_distance): 20 mm range
    # noise gives about 10 cm, 5 mm keeps the 5 cm. The polish keeps a share of where it
    # starts, and the KISS-ICP stages start it short along the motion; a fixed 5 cm cut (2
    # robust sigmas at 20 mm) made that share larger (docs/benchmarks.md, "Thirteenth round").
    line_max_sigmas: float = 7.0
    line_max_reach: float = 0.15
    line_kernel: float = 0.01
    # The Cauchy scale is at least this many robust sigmas (1.4826 MAD) of the current
    # residuals (0: line_kernel fixed). A scale below the range noise (20 mm noise against
    # 10 mm) uses only the points that happen to lie near their line: a noisier match, and
    # a polish that converges slowly, so that 10 iterations leave part of the KISS-ICP
    # stages' offset (about 0.4 mm along the motion, from the coarse stages) in the match.
    # 4 (2 before) with the growing correspondence distance: the 240-degree matches at 20 mm
    # half as short, the wheel's RMS error 14 % smaller (docs/benchmarks.md, "Thirteenth round").
    line_kernel_sigmas: float = 4.0
    # Per KISS-ICP stage: the stages need only land in the polish's basin; 5 (10 before) cut
    # a first-pass match's CPU by a seventh, the accuracy as it was (docs/benchmarks.md).
    max_iterations: int = 5
    # A match that fails its checks is tried once more the thorough way (every point, this
    # many iterations a stage): a far-off guess (a laser mounted backwards, a wheel 10x too
    # big) needs it, good guesses never pay for it. 0: no second try.
    fallback_iterations: int = 200
    convergence: float = 1e-6
    inlier_distance: float = 0.05
    min_overlap: float = 0.5
    max_rmse: float = 0.03
    max_range: float = 30.0
    # Each match's information about its pose (Match.information), and the cost whitening
    # each pair by it plus the noise the matches leave (calib.cost.PairCost.weigh); False:
    # every pair alike, by one robustly estimated noise. On, the 240-degree scanner's errors
    # are 7-27 % smaller, the 360-degree one's as they were (docs/benchmarks.md, "Ninth
    # round" and "Tenth round").
    weigh_matches: bool = True
    # Processes matching pairs in parallel (1: in this process). The CLI uses every core;
    # the agent's low-priority worker keeps 1 so as to leave a core to the drivers.
    workers: int = 1
    # The refining pass (scans deskewed with the first solution, same key instants):
    # True re-polishes each pair from its first match; False matches again from odometry.
    warm_refine: bool = True
    # Point-to-line iterations of that warm re-polish at most (0: line_iterations): it runs
    # until it converges (line_stop). A match along a wall or a corridor walks a
    # millimetre an iteration for 20 iterations; stopping at 5 left that walk in the
    # result. 30 with a 0.01 mm stop: 10-14 % less wheel error on the 240-degree scanner,
    # 1-3 % less on the 360-degree one, at no cost in time (docs/benchmarks.md).
    refine_iterations: int = 30
    # Point-to-line iterations of a pass whose matches a warm refining pass polishes again
    # (0: line_iterations): its matches give only the first solution and the refining
    # pass's starts, so they need not converge to the micrometre; 10 -> 6: a quarter fewer
    # polish iterations (8570 -> 6382 on the 20-minute log), the accuracy as it was
    # (docs/benchmarks.md).
    first_iterations: int = 6


@dataclass(frozen=True)
class Match:
    """The laser's relative pose (x, y, theta) from the target scan to the source scan."""

    pose: np.ndarray
    overlap: float
    rmse: float
    ok: bool
    reason: str = ""  # for people
    rejected: DropReason | None = None  # why not ok, as a value
    # The polish's information about the pose (3x3, the inverse of its covariance, in the
    # target's frame): J^T W J of the last point-to-line iteration over its robust residual
    # variance. None: no polish ran.
    information: np.ndarray | None = None


def scan_points(
    ranges: np.ndarray, angles: np.ndarray, beam_poses: np.ndarray | None = None
) -> np.ndarray:
    """Points (N, 2) of the finite beams, deskewed by per-beam laser poses if given.

    ``beam_poses`` (B, 3): the laser's pose at each beam's time relative to its pose at
    the scan's reference time, so the points land in the reference-time laser frame.
    """
    valid = np.isfinite(ranges)
    r = ranges[valid].astype(float)
    a = angles[valid]
    pts = np.stack((r * np.cos(a), r * np.sin(a)), axis=-1)
    if beam_poses is not None:
        pts = transform_points(beam_poses[valid], pts)
    return pts


def _moved(points: np.ndarray, before: np.ndarray, after: np.ndarray) -> float:
    """At most how far a change of pose from ``before`` to ``after`` moves any of
    ``points`` (N, 2; N > 0): the translation plus the farthest point's arc."""
    step = np.asarray(after, dtype=float) - np.asarray(before, dtype=float)
    reach = float(np.max(np.hypot(points[:, 0], points[:, 1])))
    return float(np.hypot(step[0], step[1])) + reach * abs(float(wrap(step[2])))


def _as3d(points: np.ndarray) -> np.ndarray:
    return np.column_stack((points, np.zeros(len(points))))


# Consecutive points (in beam order) lie on one line when their bearings are at most this
# many of the scan's typical bearing steps apart and their ranges within JUMP_M + JUMP_REL r.
GAP_STEPS = 1.5
JUMP_M, JUMP_REL = 0.05, 0.02


def inner_points(points: np.ndarray, end_beams: int) -> np.ndarray:
    """Which points (N, 2, in beam order) have ``end_beams`` unbroken neighbours on each
    side: no missing beam, no jump in range. All True when ``end_beams`` is 0, or when
    fewer than half would be inner (points not in beam order: nothing is left out)."""
    n = len(points)
    if end_beams <= 0 or n < 2 * end_beams + 3:
        return np.ones(n, dtype=bool)
    rng = np.hypot(points[:, 0], points[:, 1])
    bearing = np.arctan2(points[:, 1], points[:, 0])
    step = np.abs(np.angle(np.exp(1j * np.diff(bearing))))
    typical = float(np.median(step))
    link = (step <= GAP_STEPS * typical) & (
        np.abs(np.diff(rng)) <= JUMP_M + JUMP_REL * np.minimum(rng[:-1], rng[1:])
    )
    # broken[k]: a break within end_beams links on either side of point k.
    broken = np.concatenate(([True] * end_beams, ~link, [True] * end_beams)).astype(int)
    window = np.convolve(broken, np.ones(2 * end_beams, dtype=int), mode="valid")
    inner = window[: n] == 0
    return inner if inner.sum() >= n // 2 else np.ones(n, dtype=bool)


def _median(values: np.ndarray) -> float:
    """np.median of a 1-D array, without its wrapper's overhead (the polish's hot loop)."""
    m = len(values) // 2
    if len(values) % 2:
        return float(np.partition(values, m)[m])
    part = np.partition(values, (m - 1, m))
    return 0.5 * float(part[m - 1] + part[m])


_TINY = 1e-9 * np.eye(3)


def _solve3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The 3x3 normal equations a x = b, a damped by 1e-9 (a pose that nothing constrains
    in some direction stays put in it)."""
    return np.linalg.solve(a + _TINY, b)


# k-d tree leaves smaller than SciPy's 16: the same answers, about 5 % faster to build and
# ask for 1,440-point scans (measured).
LEAF_SIZE = 8


class Target:
    """A scan prepared once: its points, k-d tree, local line normals and which points
    are away from line ends (``inner``)."""

    def __init__(self, points: np.ndarray, neighbours: int, end_beams: int = 0) -> None:
        self.points = points
        self.inner = inner_points(points, end_beams)
        self.tree = cKDTree(points, leafsize=LEAF_SIZE)
        self._neighbours: np.ndarray | None = None
        self._smooth: tuple[np.ndarray, np.ndarray] | None = None
        k = min(neighbours, len(points))
        if k < 2:  # no scatter to fit a line to: no normals (never matched: too few points)
            self.normal_x = self.normal_y = np.zeros(len(points))
            return
        _, nbr = self.tree.query(points, k=k)
        # Each point's neighbours' coordinates (N, k) about their mean: x and y apart, in
        # rows a contiguous sum runs along (the same values as (N, k, 2) at 0.6 the time).
        x, y = points[:, 0][nbr], points[:, 1][nbr]
        x = x - x.mean(axis=1, keepdims=True)
        y = y - y.mean(axis=1, keepdims=True)
        sxx, syy, sxy = (x * x).sum(axis=1), (y * y).sum(axis=1), (x * y).sum(axis=1)
        # The direction of least spread of the 2x2 scatter, in closed form.
        major = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)
        self.normal_x, self.normal_y = -np.sin(major), np.cos(major)  # local line normals
        self._neighbours = nbr

    def smooth_normals(self) -> tuple[np.ndarray, np.ndarray]:
        """The normals averaged over each point's neighbours (signs aligned), computed once.
        A normal from a few noisy points tilts at random, and along a wall such tilts add
        up to a constraint that is not there; the average tilts far less."""
        if self._smooth is None:
            if self._neighbours is None:  # too few points for normals
                self._smooth = (self.normal_x, self.normal_y)
                return self._smooth
            nbr = self._neighbours
            nx, ny = self.normal_x[nbr], self.normal_y[nbr]
            own_x, own_y = self.normal_x[:, None], self.normal_y[:, None]
            sign = np.where(nx * own_x + ny * own_y < 0, -1.0, 1.0)
            sx, sy = (nx * sign).sum(axis=1), (ny * sign).sum(axis=1)
            length = np.maximum(np.hypot(sx, sy), 1e-12)
            self._smooth = (sx / length, sy / length)
        return self._smooth


# Scans prepared as targets, kept by a matcher: consecutive pairs share a scan (the source
# of one is the target of the next), and a worker's chunk of tasks is consecutive pairs.
PREPARED_KEPT = 4


class PairMatcher:
    """Register a source scan to a target scan with KISS-ICP (point-to-point, robust)."""

    def __init__(
        self, settings: MatchSettings | None = None,
        prepared: dict[tuple[int, int], Target] | None = None,
    ) -> None:
        """``prepared``: the scans prepared as targets, shared with other matchers whose
        settings prepare them alike (``line_neighbours``, ``line_end_beams``)."""
        self.settings = settings or MatchSettings()
        s = self.settings
        self._prepared: dict[tuple[int, int], Target] = {} if prepared is None else prepared
        self._registration = kiss._Registration(
            max_num_iterations=s.max_iterations,
            convergence_criterion=s.convergence,
            max_num_threads=1,
        )
        self._thorough = kiss._Registration(
            max_num_iterations=max(s.fallback_iterations, 1),
            convergence_criterion=s.convergence,
            max_num_threads=1,
        )

    def match(self, target: np.ndarray, source: np.ndarray, guess: np.ndarray) -> Match:
        s = self.settings
        if len(target) < 20 or len(source) < 20:
            return Match(
                np.asarray(guess, float), 0.0, np.inf, False, "too few points",
                DropReason.TOO_FEW_POINTS,
            )
        target3 = kiss._Vector3dVector(_as3d(target))
        source3 = kiss._Vector3dVector(_as3d(source))
        lines = self.target(target)
        n = len(s.stages)
        per_voxel = s.stage_points_per_voxel or (s.max_points_per_voxel,) * n
        thin = s.stage_source_voxel or (0.0,) * n
        start = self._stages(target3, source3, guess, per_voxel, thin, cheap=True)
        first = self._reflected(lines, source, start, self.polish(lines, source, start))
        if first.ok or s.fallback_iterations <= 0:
            return first
        every = (s.max_points_per_voxel,) * n
        start = self._stages(target3, source3, guess, every, (0.0,) * n, cheap=False)
        second = self._reflected(lines, source, start, self.polish(lines, source, start))
        return second if second.ok else first

    def _reflected(self, target: Target, source: np.ndarray, start: np.ndarray,
                   polished: Match) -> Match:
        """``polished`` (polished from ``start``) with its pose averaged with a polish from
        ``start`` reflected through it (``line_reflect``); the checks and information are
        ``polished``'s. As it was if the second polish fails its checks or ends farther
        from the first's pose than that from its start (another basin: a featureless view)."""
        if not (self.settings.line_reflect and polished.ok and len(source)):
            return polished
        pose = np.asarray(polished.pose, dtype=float)
        offset = pose - np.asarray(start, dtype=float)
        offset[2] = wrap(offset[2])
        other = self.polish(target, source, pose + offset)
        if not other.ok or _moved(source, pose, other.pose) > _moved(source, start, pose):
            return polished
        apart = np.asarray(other.pose, dtype=float) - pose
        apart[2] = wrap(apart[2])
        return replace(polished, pose=pose + 0.5 * apart)

    def polish_from(self, target: np.ndarray, source: np.ndarray, guess: np.ndarray) -> Match:
        """The polish straight from ``guess`` (no KISS-ICP stages) when the guess lay in its
        basin: the polished pose moves no source point by more than half the polish's
        correspondence distance from where the guess put it, and passes the checks. Else
        the full match from ``guess``: a guess a few centimetres off can polish into a
        wrong pose that passes the checks. Either way reflected (:meth:`_reflected`)."""
        lines = self.target(target)
        polished = self.polish(lines, source, guess)
        basin = 0.5 * self.settings.line_max_distance
        if polished.ok and len(source) and _moved(source, guess, polished.pose) <= basin:
            return self._reflected(lines, source, guess, polished)
        return self.match(target, source, guess)

    def _stages(
        self,
        target3: object,
        source3: object,
        guess: np.ndarray,
        per_voxel: tuple[int, ...],
        thin: tuple[float, ...],
        cheap: bool,
    ) -> np.ndarray:
        """KISS-ICP coarse to fine from ``guess``: the cheap way, or the thorough one."""
        s = self.settings
        registration = self._registration if cheap else self._thorough
        m = to_matrix(guess)
        for k, (voxel, max_correspondence, kernel) in enumerate(s.stages):
            voxel_map = kiss._VoxelHashMap(
                voxel_size=voxel, max_distance=s.max_range, max_points_per_voxel=per_voxel[k]
            )
            voxel_map._add_points(target3)
            src = source3 if thin[k] <= 0 else kiss._voxel_down_sample(source3, thin[k])
            m = registration._align_points_to_map(
                points=src, voxel_map=voxel_map, initial_guess=m,
                max_correspondance_distance=max_correspondence, kernel=kernel,
            )
        return from_matrix(m)

    def polish(self, target: Target, source: np.ndarray, pose: np.ndarray) -> Match:
        """Point-to-line from ``pose`` and the quality checks (also a warm-started re-match
        of scans deskewed again: the pose barely moves)."""
        s = self.settings
        if len(target.points) < 20 or len(source) < 20:
            return Match(
                np.asarray(pose, float), 0.0, np.inf, False, "too few points",
                DropReason.TOO_FEW_POINTS,
            )
        information, asked = None, None
        if s.line_iterations:
            pose, information, asked = self._point_to_line(target, source, pose)
        overlap, rmse = self.quality(target, source, pose, asked)
        if overlap < s.min_overlap:
            return Match(
                pose, overlap, rmse, False, f"overlap {overlap:.2f} < {s.min_overlap}",
                DropReason.OVERLAP, information,
            )
        if rmse > s.max_rmse:
            return Match(
                pose, overlap, rmse, False, f"rmse {rmse:.3f} m > {s.max_rmse}", DropReason.RMSE,
                information,
            )
        return Match(pose, overlap, rmse, True, information=information)

    def point_to_line(
        self, target: Target | np.ndarray, source: np.ndarray, pose: np.ndarray
    ) -> np.ndarray:
        """Refine ``pose`` by robust Gauss-Newton on source-point distances to the target's
        local lines (normals from nearest neighbours; symmetric: the mean of both scans'
        normals), points near line ends left out (``line_end_beams``)."""
        return self._point_to_line(target, source, pose)[0]

    def _point_to_line(
        self, target: Target | np.ndarray, source: np.ndarray, pose: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray | None, Asked]:
        """:meth:`point_to_line`'s pose, its information (``Match.information``; None
        when no iteration had enough points), and what it asked the target's tree (for
        :meth:`quality`)."""
        s = self.settings
        last = None
        if not isinstance(target, Target):
            target = self.target(target)
        points = target.points
        src = self.target(source) if (s.line_symmetric or s.line_end_beams > 0) else None
        use = src.inner if src is not None else np.ones(len(source), dtype=bool)
        source = source[use]
        src_x = src_y = None  # the source's normals, for the symmetric polish
        if src is not None and s.line_symmetric:
            src_x, src_y = src.normal_x[use], src.normal_y[use]
        pose = np.asarray(pose, dtype=float).copy()
        nearest = queried = MovingNearest(target.tree, s.line_max_distance)
        for _ in range(s.line_iterations):
            moved = transform_points(pose, source)
            d, idx = nearest.query(moved)
            queried = nearest  # the quality check reuses the last neighbours asked
            ok = np.isfinite(d)
            ok[ok] = target.inner[idx[ok]]
            if ok.sum() < 10:
                break
            pair = idx[ok]
            # The normals and points as x and y columns: fewer, cheaper array operations.
            nx, ny = target.normal_x[pair], target.normal_y[pair]
            if src_x is not None and src_y is not None:
                c, sn = np.cos(pose[2]), np.sin(pose[2])
                sx, sy = src_x[ok], src_y[ok]
                rx, ry = c * sx - sn * sy, sn * sx + c * sy  # into the target's frame
                flip = np.where(rx * nx + ry * ny < 0, -1.0, 1.0)
                nx = nx + rx * flip
                ny = ny + ry * flip
                length = np.sqrt(nx * nx + ny * ny)
                nx /= length
                ny /= length
            p = moved[ok]
            q = points[pair]
            px, py = p[:, 0], p[:, 1]
            r = nx * (px - q[:, 0]) + ny * (py - q[:, 1])
            # d(moved)/d(theta) = perpendicular of (moved - translation)
            jac = np.column_stack((nx, ny, ny * (px - pose[0]) - nx * (py - pose[1])))
            kernel = s.line_kernel
            if s.line_kernel_sigmas > 0 or s.line_max_sigmas > 0:
                spread = 1.4826 * _median(np.abs(r))
                kernel = max(kernel, s.line_kernel_sigmas * spread)
                reach = min(s.line_max_sigmas * spread, s.line_max_reach)
                if reach > nearest.bound:  # wider from the next iteration on, never narrower
                    nearest = MovingNearest(target.tree, reach)
            w = 1.0 / (1.0 + (r / kernel) ** 2)  # Cauchy weights
            step = _solve3(jac.T @ (jac * w[:, None]), -(jac.T @ (w * r)))
            pose += step
            last = (pair, px, py, w, r)
            stop = s.line_stop
            if abs(step[0]) < stop and abs(step[1]) < stop and abs(step[2]) < 0.1 * stop:
                break
        asked = Asked(queried, use)
        if last is None or not s.weigh_matches:
            return pose, None, asked
        return pose, self._information(target, pose, *last), asked

    @staticmethod
    def _information(
        target: Target, pose: np.ndarray, pair: np.ndarray, px: np.ndarray, py: np.ndarray,
        w: np.ndarray, r: np.ndarray,
    ) -> np.ndarray:
        """``Match.information`` from the last iteration's correspondences: J^T W J over
        the weighted residual variance, J from the target's smoothed normals."""
        smooth_x, smooth_y = target.smooth_normals()
        nx, ny = smooth_x[pair], smooth_y[pair]
        jac = np.column_stack((nx, ny, ny * (px - pose[0]) - nx * (py - pose[1])))
        variance = float(w @ (r * r)) / max(float(w.sum()) - 3.0, 1.0)
        return (jac.T @ (jac * w[:, None])) / max(variance, 1e-12)

    def target(self, points: np.ndarray) -> Target:
        """``points`` prepared as a target with these settings (the last few kept: a scan
        that was a pair's source is the next pair's target)."""
        key = (len(points), hash(points.tobytes()))
        kept = self._prepared.get(key)
        if kept is not None and np.array_equal(kept.points, points):
            return kept
        prepared = Target(points, self.settings.line_neighbours, self.settings.line_end_beams)
        if len(self._prepared) >= PREPARED_KEPT:
            del self._prepared[next(iter(self._prepared))]
        self._prepared[key] = prepared
        return prepared

    def quality(
        self, target: Target | np.ndarray, source: np.ndarray, pose: np.ndarray,
        asked: Asked | None = None,
    ) -> tuple[float, float]:
        """Fraction of source points within the inlier distance, and their RMS distance.
        ``asked``: the polish's nearest neighbours of the points it used, whose candidates
        answer for those points (the tree's answers, at a fraction of the cost)."""
        tree = target.tree if isinstance(target, Target) else cKDTree(target)
        bound = self.settings.inlier_distance
        moved = transform_points(pose, source)
        if asked is not None and asked.fits(bound, len(source)):
            d = np.empty(len(source))
            d[asked.use] = asked.nearest.query(moved[asked.use])[0]
            rest = ~asked.use
            if rest.any():
                d[rest] = tree.query(moved[rest], distance_upper_bound=bound)[0]
        else:
            d, _ = tree.query(moved, distance_upper_bound=bound)
        inliers = d < bound
        overlap = float(inliers.mean())
        rmse = float(np.sqrt(np.mean(d[inliers] ** 2))) if inliers.any() else np.inf
        return overlap, rmse


@dataclass(frozen=True)
class Asked:
    """The polish's nearest neighbours (``nearest``) of the source points it used (``use``,
    of all the source's points)."""

    nearest: MovingNearest
    use: np.ndarray

    def fits(self, bound: float, n_source: int) -> bool:
        """Whether they can answer a query of all ``n_source`` points within ``bound``."""
        return (self.nearest.bound >= bound and len(self.use) == n_source
                and self.nearest.asked(int(self.use.sum())))
