"""The laser's own motion between paired key instants, from scans or from a pose stream.

Computed before each optimisation pass, not inside it: T_L(i, j) depends on no calibrated
parameter except through the deskew (a second-order effect), which uses the pass's
starting parameters: the initial guess, then the first pass's solution.
"""

from __future__ import annotations

import multiprocessing
import threading
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import BrokenExecutor, Executor, Future, ProcessPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from itertools import islice

import numpy as np

from calib.matching import Match, MatchSettings, PairMatcher, scan_points
from calib.odometry import Odometry
from contract.arrays import PoseStream, Scans
from contract.params import joint_clock, laser_pose
from contract.result import DropReason
from contract.se2 import conjugate, inverse, relative


@dataclass(frozen=True)
class LaserMotions:
    """Key instants (laser-clock s), pairs (P, 2) into them, laser motion (P, 3) per pair."""

    key_times: np.ndarray
    pairs: np.ndarray
    motion: np.ndarray
    ok: np.ndarray
    reasons: list[str]  # for people: "pair i-j: why"
    rejections: list[DropReason] = field(default_factory=list)  # why, as values
    # Each key scan's deskewed points by scan index, as matched (kept on request only:
    # ``scan_motions(keep_points=True)``), for the cross-laser matches of the same pass.
    key_points: dict[int, np.ndarray] = field(default_factory=dict, repr=False, compare=False)
    # Each match's information about its pose (P, 3, 3; ``Match.information``, zeros where
    # there was none); None: not asked for (``MatchSettings.weigh_matches``) or not from
    # scan matches (a pose stream).
    information: np.ndarray | None = field(default=None, repr=False, compare=False)


def pose_stream_motions(
    poses: PoseStream, keys: np.ndarray, key_times: np.ndarray, pairs: np.ndarray
) -> LaserMotions:
    """Relative laser poses straight from the stream (bad ones are trimmed by the solver)."""
    p = poses.poses[keys]
    motion = relative(p[pairs[:, 0]], p[pairs[:, 1]])
    return LaserMotions(key_times, pairs, motion, np.ones(len(pairs), dtype=bool), [])


def laser_of_robot(extrinsic: np.ndarray, robot_motion: np.ndarray) -> np.ndarray:
    """T_L = X^-1 * T_R * X: a robot motion seen by a laser mounted at X."""
    return conjugate(inverse(extrinsic), robot_motion)


def deskewed_points(
    scans: Scans,
    k: int,
    odometry: Odometry,
    t0: int,
    params: dict[str, float],
    extrinsic: np.ndarray,
    robot_ref: np.ndarray,
    deskew: bool,
    sample_poses: np.ndarray | None = None,
) -> np.ndarray:
    """Points of scan k in the laser frame at its reference time, corrected for motion.

    ``sample_poses``: ``odometry.sample_poses(p)``, integrated once for every scan."""
    ranges = scans.ranges[k]
    if not deskew or scans.time_increment <= 0.0:
        return scan_points(ranges, scans.angles)
    n = len(ranges)
    start = joint_clock((int(scans.stamps_ns[k]) - t0) * 1e-9, params)
    beam_times = start + scans.time_increment * np.arange(n)
    robot = odometry.poses_at(beam_times, params, sample_poses)
    beam_poses = laser_of_robot(extrinsic, relative(robot_ref, robot))
    return scan_points(ranges, scans.angles, beam_poses)


def scan_motions(
    scans: Scans,
    keys: np.ndarray,
    key_times: np.ndarray,
    pairs: np.ndarray,
    odometry: Odometry,
    t0: int,
    params: dict[str, float],
    settings: MatchSettings,
    deskew: bool,
    progress: Callable[[str, int, int], None] | None = None,
    previous: LaserMotions | None = None,
    polished_again: bool = False,
    keep_points: bool = False,
) -> LaserMotions:
    """Match each pair's scans once with KISS-ICP, the guess from odometry (initial p).

    With ``previous`` (pairs of the same key instants matched with scans deskewed by
    other parameters: ``params`` are then a solution), each of its pairs is only polished
    again from its previous pose (deskewing with a nearby solution moves the points by
    millimetres, well inside the point-to-line basin); a pair it lacks is polished from
    the odometry guess (``POLISH``).
    ``polished_again``: a warm refining pass will polish these matches again, so they
    take ``first_iterations`` point-to-line iterations. ``keep_points``: the result keeps
    each key scan's deskewed points (``LaserMotions.key_points``).
    """
    extrinsic = np.array(laser_pose(params))
    samples = odometry.sample_poses(params)  # once, not once a scan (cost linear in log length)
    robot = odometry.poses_at(joint_clock(key_times, params), params, samples)
    points: dict[int, np.ndarray] = {}

    def key_points(n: int) -> np.ndarray:  # deskewed when first needed, then kept
        if n not in points:
            points[n] = deskewed_points(
                scans, int(keys[n]), odometry, t0, params, extrinsic, robot[n], deskew, samples
            )
        return points[n]

    starts = np.array(
        [laser_of_robot(extrinsic, relative(robot[i], robot[j])) for i, j in pairs]
    ).reshape(-1, 3)
    how = [FIRST if polished_again else FULL] * len(pairs)
    if previous is not None:  # its pairs polished again, any others from odometry
        earlier = {(int(i), int(j)): n for n, (i, j) in enumerate(previous.pairs)}
        for n, (i, j) in enumerate(pairs):
            before = earlier.get((int(i), int(j)))
            if before is None:
                how[n] = POLISH
            else:
                starts[n], how[n] = previous.motion[before], WARM
    # A generator: workers match the first pairs while the later scans are deskewed.
    tasks = (
        (key_points(int(i)), key_points(int(j)), starts[n], how[n])
        for n, (i, j) in enumerate(pairs)
    )
    motion = np.zeros((len(pairs), 3))
    information = np.zeros((len(pairs), 3, 3)) if settings.weigh_matches else None
    ok = np.zeros(len(pairs), dtype=bool)
    reasons: list[str] = []
    rejections: list[DropReason] = []
    for n, m in enumerate(match_all(tasks, settings, len(pairs))):
        i, j = pairs[n]
        motion[n], ok[n] = m.pose, m.ok
        if information is not None and m.information is not None:
            information[n] = m.information
        if not m.ok:
            reasons.append(f"pair {i}-{j}: {m.reason}")
            assert m.rejected is not None, "a rejected match names its reason"
            rejections.append(m.rejected)
        if progress:
            progress("match", n + 1, len(pairs))
    kept = {int(keys[n]): p for n, p in points.items()} if keep_points else {}
    return LaserMotions(key_times, pairs, motion, ok, reasons, rejections, kept, information)


# How a pair is matched: in full; in full with first_iterations (a warm re-polish will
# follow); only polished again from a previous match (refine_iterations); or polished
# (line_iterations) from an odometry guess with calibrated parameters, which lands in the
# polish's basin as the KISS-ICP stages do, matched in full only if that fails its checks.
FULL, FIRST, WARM, POLISH = "full", "first", "warm", "polish"
Task = tuple[np.ndarray, np.ndarray, np.ndarray, str]  # target, source, start, how
# Fewer pairs than this are matched in this process unless workers were started ahead
# (``match_workers``): starting the fork server and its workers (about half a second)
# costs more than it saves (a 2.5-minute log has ~75 pairs).
MIN_PARALLEL_TASKS = 150
_matcher: PairMatcher | None = None
_first: PairMatcher | None = None  # first_iterations
_refiner: PairMatcher | None = None  # the warm re-polish: refine_iterations


def _match_one(task: Task) -> Match:
    target, source, start, how = task
    assert _matcher is not None and _first is not None and _refiner is not None
    if how == WARM:
        return _refiner.polish(_refiner.target(target), source, start)
    if how == POLISH:
        return _matcher.polish_from(target, source, start)
    return (_first if how == FIRST else _matcher).match(target, source, start)


def _init_worker(settings: MatchSettings) -> None:
    global _matcher, _first, _refiner
    prepared: dict = {}  # one cache of prepared scans: a pass mixes the ways of matching
    _matcher = PairMatcher(settings, prepared)
    first = settings.first_iterations or settings.line_iterations
    _first = PairMatcher(replace(settings, line_iterations=first), prepared)
    iterations = settings.refine_iterations or settings.line_iterations
    _refiner = PairMatcher(replace(settings, line_iterations=iterations), prepared)


def _pool(settings: MatchSettings, workers: int, method: str = "forkserver") -> Executor:
    """``workers`` matching processes, started now: from a fork server (see ``match_all``),
    or forked from this process (``method="fork"``: only while it runs no other thread).
    An executor, not a ``multiprocessing.Pool``: a worker that dies (killed, or failing to
    start) breaks it (``BrokenProcessPool``) where a pool would wait for its task for ever."""
    context = multiprocessing.get_context(method)
    if method == "forkserver":
        context.set_forkserver_preload([__name__])
    executor = ProcessPoolExecutor(
        workers, mp_context=context, initializer=_init_worker, initargs=(settings,)
    )
    for _ in range(workers):  # a task each starts every worker now (when forked: the first)
        executor.submit(int)
    return executor


def _match_some(tasks: list[Task]) -> list[Match]:
    return [_match_one(task) for task in tasks]


class MatchWorkers:
    """Matching processes started ahead; ``match_all`` uses them from the first pair on.

    A caller running no other thread (the command line, before it reads the log) forks
    them from itself, there and then: a few milliseconds, and they inherit the modules it
    has imported (NumPy, SciPy, KISS-ICP). Otherwise they come from a fork server, started
    in a thread so that its start-up (its own imports, about half a second of CPU, which
    on a busy 2-core machine cost the read as much) overlaps what the caller does next."""

    def __init__(self, settings: MatchSettings) -> None:
        self.settings = settings
        self._pool: Executor | None = None
        self._error: BaseException | None = None
        self.method = "fork" if threading.active_count() == 1 else "forkserver"
        self._thread = threading.Thread(target=self._start, name="match-workers", daemon=True)
        if self.method == "fork":
            self._start()  # from this (the only) thread: no lock held elsewhere to inherit
        else:
            self._thread.start()

    def _start(self) -> None:
        try:
            self._pool = _pool(self.settings, self.settings.workers, self.method)
        except Exception as exc:  # matching falls back to this process
            self._error = exc

    def pool(self) -> Executor | None:
        """The started workers (waits for the start-up if it is still under way); None if
        they could not start or have failed since (``error`` says why): the pairs are then
        matched in this process."""
        if self._thread.ident is not None:  # started in the thread
            self._thread.join()
        return self._pool

    def failed(self, exc: BaseException) -> None:
        """The workers broke (``exc``): later matches are made in this process."""
        self._error = exc
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None

    @property
    def error(self) -> BaseException | None:
        return self._error

    def close(self) -> None:
        if self._thread.ident is not None:
            self._thread.join()
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


_ahead: MatchWorkers | None = None


@contextmanager
def match_workers(settings: MatchSettings) -> Iterator[MatchWorkers | None]:
    """Within the block, ``match_all`` with these settings matches in ``settings.workers``
    processes started now, in the background, from the first pair on; ``workers`` <= 1:
    nothing is started. One block at a time, per process (the command line's)."""
    global _ahead
    if settings.workers <= 1:
        yield None
        return
    if _ahead is not None:
        raise RuntimeError("match_workers blocks do not nest")
    _ahead = MatchWorkers(settings)
    try:
        yield _ahead
    finally:
        ahead, _ahead = _ahead, None
        ahead.close()


def match_all(
    tasks: Iterable[Task], settings: MatchSettings, count: int | None = None
) -> Iterator[Match]:
    """The matches of ``tasks`` (``count`` of them, if it is an iterator) in order; in
    ``settings.workers`` processes when above 1 (from the first pair on with workers
    started ahead, else from MIN_PARALLEL_TASKS).

    Without workers started ahead, the processes come from a fork server (a clean,
    single-threaded process that has imported this module once), never forked from the
    caller: a caller with threads (progress bars, a Zenoh session, drivers) would hand a
    child a lock some thread held; ``MatchWorkers`` forks only a caller with no other
    thread. Each task carries its two scans' points (tens of kB), so nothing is read
    again; an iterator of tasks is consumed as the workers take them. Workers that break
    (one killed, say) leave the remaining pairs to this process, with the same matches."""
    if count is None:
        tasks = list(tasks)
        count = len(tasks)
    workers = min(settings.workers, count)
    ahead = _ahead if _ahead is not None and _ahead.settings == settings else None
    pool = ahead.pool() if ahead is not None else None
    if workers <= 1 or (pool is None and count < MIN_PARALLEL_TASKS):
        _init_worker(settings)
        yield from map(_match_one, tasks)
        return
    # Chunks of a few pairs: few messages, and no worker idle long at the end.
    chunk = max(1, min(8, count // (8 * workers)))
    if pool is not None:
        yield from _in_workers(pool, workers, iter(tasks), chunk, settings, ahead)
        return
    with _pool(settings, workers) as own:
        yield from _in_workers(own, workers, iter(tasks), chunk, settings, None)


def _in_workers(
    pool: Executor, workers: int, tasks: Iterator[Task], chunk: int, settings: MatchSettings,
    ahead: MatchWorkers | None,
) -> Iterator[Match]:
    """The matches of ``tasks`` from the ``workers`` processes of ``pool``, in order,
    ``chunk`` tasks a message, two messages a worker in flight (the tasks taken only as
    the workers need them). If the workers break, the rest are matched here."""
    in_flight: deque[tuple[list[Task], Future[list[Match]] | None]] = deque()
    broken: BrokenExecutor | None = None

    def fail(exc: BrokenExecutor) -> None:
        nonlocal broken
        broken = exc
        if ahead is not None:
            ahead.failed(exc)
        _init_worker(settings)  # the rest in this process

    def send() -> bool:
        some = list(islice(tasks, chunk))
        if not some:
            return False
        future = None
        if broken is None:
            try:
                future = pool.submit(_match_some, some)
            except BrokenExecutor as exc:
                fail(exc)
        in_flight.append((some, future))
        return True

    while len(in_flight) < 2 * workers and send():
        pass
    while in_flight:
        some, future = in_flight.popleft()
        if future is not None and broken is None:
            try:
                done = future.result()
            except BrokenExecutor as exc:
                fail(exc)
            else:
                yield from done
                send()
                continue
        yield from map(_match_one, some)
        send()


__all__ = [
    "LaserMotions",
    "MatchWorkers",
    "laser_of_robot",
    "match_all",
    "match_workers",
    "pose_stream_motions",
    "scan_motions",
]
