"""Online detection of the calibration manoeuvre from joint states.

The manoeuvre: a curve of steadily decreasing radius one way (the inward spiral), then,
without stopping, a curve of steadily increasing radius the other way (the outward
spiral), at low speed; the halves turn ``min_turns`` on average and each at least 3/4 of
it (parameters still to be calibrated bias the turn seen, one half up, the other down).
Either handedness, driven forwards or (consistently) backwards.

How: the joint samples become body motion with the model's ``increments`` and the current
calibration; the motion is cut into chunks of ``chunk_length`` m (or ``chunk_angle`` rad),
each giving a radius |travel / turn| and a turn sign. A run of chunks turning one way whose
radius never rises more than ``radius_tolerance`` above its running minimum is an inward
candidate; when it breaks, it counts if (from its earliest good start) it turned enough,
its radius fell by ``min_radius_ratio`` from the first to the last eighth of its turn, and
fell in each eighth by ``min_steady_change`` (steadily: circles then a short spiral are not
it). Within ``max_reversal_travel`` m the robot must then turn the other way (the steering
swings over); from the tightest chunk of that swing on, the radius must not fall more than
the tolerance below its running maximum. That run ends at a straight, a reversal of travel,
a turn the same way again, or a stop: its longest part that passes the same tests mirrored
completes the manoeuvre, and ``feed`` returns a ``Detection`` once. A stop of 0.5 s ends a
complete outward half (the robot has finished); a stop of up to ``max_pause`` s elsewhere
(at the reversal, say) is tolerated, a longer one ends the attempt: the issue's "without
stopping" is read as "no stop longer than max_pause". ``finish()`` closes the stream.

A model whose manoeuvre drives the pair forwards and then in reverse (its parameters
differ by direction: ``contract.params`` ``Manoeuvre.reverse``) gets one Detection
spanning both: a pair waits for a pair driven the other way while a candidate is under
way, and comes alone after ``PAIR_WAIT_S`` without one (or ``PAIR_HOLD_S`` in all): its
calibration then says what to drive.
A holonomic robot's sideways motion counts as travel (chunks of the body's |motion|).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from calib.models import KinematicModel, get_model
from contract.sections import DetectorSection

IDLE, SPIRAL_IN, SPIRAL_OUT = "idle", "spiral_in", "spiral_out"
_STILL_SPEED = 0.02  # m/s: slower than this is standing still
# Each half must turn this share of min_turns, both together twice min_turns: parameters
# still to calibrate bias the turn seen (a curvature offset), one half up, the other down.
_HALF_SHARE = 0.75
_SLICES = 8  # a half's turn in eighths: ratio from the first to the last, steady in each
_STOP_TIME = 0.5  # s: a stop this long after a complete outward half ends the manoeuvre
_MAX_CHUNKS = 4000  # a candidate keeps at most this many chunks (hours of circling)
PAIR_WAIT_S = 30.0  # s without a candidate after which a pair waits no more for its reverse
PAIR_HOLD_S = 600.0  # s a pair waits at most for its reverse


@dataclass(frozen=True)
class Detection:
    """A detected manoeuvre: its window (joint clock, ns), the inward half's turning
    direction, each half's turn (rad) and the travel (m) over the window."""

    start_ns: int
    end_ns: int
    handedness: str  # "cw" or "ccw": the inward spiral's direction of turn
    turn_in: float
    turn_out: float
    travel: float
    direction: int = 1  # +1 driven forwards, -1 in reverse, 0 both (a joined window)

    def window_with_margin(self, margin_s: float) -> tuple[int, int]:
        """The window widened by ``margin_s`` on each side (ns)."""
        m = int(round(margin_s * 1e9))
        return self.start_ns - m, self.end_ns + m


@dataclass
class _Chunk:
    t0: int
    t1: int
    ds: float = 0.0  # signed travel (m)
    travel: float = 0.0  # |travel| (m)
    dth: float = 0.0  # signed turn (rad)

    @property
    def direction(self) -> int:
        """+1 forwards, -1 backwards, 0 back and forth within the chunk."""
        if abs(self.ds) < 0.5 * self.travel or self.travel == 0.0:
            return 0
        return 1 if self.ds > 0 else -1

    @property
    def sign(self) -> int:
        return 1 if self.dth > 0 else -1

    @property
    def radius(self) -> float:
        return self.travel / abs(self.dth) if self.dth else math.inf

    @property
    def speed(self) -> float:
        return self.travel / max((self.t1 - self.t0) * 1e-9, 1e-9)


def _handedness(sign: int) -> str:
    return "ccw" if sign > 0 else "cw"


class ManoeuvreDetector:
    """Feed joint samples in time order; ``feed`` returns a Detection once per manoeuvre.

    ``positions`` are in the order of the model's ``joint_roles`` and in the log contract
    (wheels cumulative rad; tricycle steering as measured, rad); ``params`` the current
    calibration (the model's defaults fill in optional parameters).
    """

    def __init__(
        self,
        model: KinematicModel | str,
        params: Mapping[str, float],
        thresholds: DetectorSection | None = None,
    ) -> None:
        self.model = get_model(model) if isinstance(model, str) else model
        defaults = {p.name: p.default for p in self.model.parameters if p.default is not None}
        self.params = {**defaults, **params}
        self.th = thresholds or DetectorSection()
        self._need = 2 * math.pi * self.th.min_turns  # rad, the mean of the halves
        self._half = _HALF_SHARE * self._need  # rad, each half at least
        self._last: tuple[int, np.ndarray] | None = None
        self._part: _Chunk | None = None
        self._still = 0.0
        self._paused = self._stopped = False
        self._both_ways = self.model.model_params.manoeuvre.reverse
        self._pending: Detection | None = None  # a pair waiting for its reverse pair
        self._busy_ns = 0  # the last sample at which a candidate was under way
        self._reset()

    # ------------------------------------------------------------------ public

    def feed(self, stamp_ns: int, positions: np.ndarray) -> Detection | None:
        """Take one joint sample; a Detection when a manoeuvre has just been completed."""
        return self._paired(self._feed(stamp_ns, positions), int(stamp_ns))

    def finish(self) -> Detection | None:
        """The end of the joint stream: a manoeuvre complete so far, if any."""
        found = self._paired(self._close(), None)
        if found is None and self._pending is not None:  # no reverse pair came
            found, self._pending = self._pending, None
        return found

    def _paired(self, found: Detection | None, now: int | None) -> Detection | None:
        """For a model driven both ways: join a pair with the following reverse one."""
        if not self._both_ways:
            return found
        pending = self._pending
        if found is not None:
            self._pending = found
            if pending is None:
                return None
            if pending.direction != found.direction:
                self._pending = None
                return Detection(
                    start_ns=pending.start_ns,
                    end_ns=found.end_ns,
                    handedness=pending.handedness,
                    turn_in=pending.turn_in + found.turn_in,
                    turn_out=pending.turn_out + found.turn_out,
                    travel=pending.travel + found.travel,
                    direction=0,
                )
            return pending  # two pairs the same way: the first comes alone
        if pending is None:
            return None
        if now is not None and self._phase != IDLE:
            self._busy_ns = now
        if (
            now is None
            or now - max(pending.end_ns, self._busy_ns) > PAIR_WAIT_S * 1e9
            or now - pending.end_ns > PAIR_HOLD_S * 1e9
        ):
            self._pending = None
            return pending
        return None

    def _feed(self, stamp_ns: int, positions: np.ndarray) -> Detection | None:
        q = np.asarray(positions, dtype=float)
        last, self._last = self._last, (int(stamp_ns), q)
        if last is None:
            return None
        dt = (stamp_ns - last[0]) * 1e-9
        if dt <= 0.0:
            self._last = last  # a repeated or late sample: ignore it
            return None
        if dt > self.th.max_pause:  # samples missing: as good as a stop
            self._part = None
            return self._pause()
        dx, dy, dth = self.model.increments(last[1][None], q[None], self.params)
        ds = math.copysign(math.hypot(float(dx[0]), float(dy[0])), float(dx[0]))
        part = self._part
        if part is None or (part.travel < 1e-4 and abs(part.dth) < 1e-4):
            part = _Chunk(last[0], last[0])  # a chunk starts when the robot moves
        part.t1, part.ds, part.travel = int(stamp_ns), part.ds + ds, part.travel + abs(ds)
        part.dth += float(dth[0])
        self._part = part
        if abs(ds) / dt < _STILL_SPEED:
            self._still += dt
        else:
            self._still, self._paused, self._stopped = 0.0, False, False
        found = None
        if part.travel >= self.th.chunk_length or abs(part.dth) >= self.th.chunk_angle:
            self._part = None
            found = self._on_chunk(part)
        if self._phase == SPIRAL_OUT and self._still >= _STOP_TIME and not self._stopped:
            self._stopped = True  # a stop after a complete outward half ends the manoeuvre
            found = found or self._flush()
            if found is None and self._phase == SPIRAL_OUT:
                found = self._finish()
                if found is not None:
                    self._reset()
        if self._still > self.th.max_pause and not self._paused:
            self._paused = True
            found = found or self._flush()
            found = found or self._pause()
        return found

    def _close(self) -> Detection | None:
        found = self._flush() or self._pause()
        self._last = None
        return found

    def _flush(self) -> Detection | None:
        """Take the partial chunk as a chunk if it travelled enough to tell a radius."""
        part, self._part = self._part, None
        if part is not None and part.travel > 0.25 * self.th.chunk_length:
            return self._on_chunk(part)
        return None

    @property
    def progress(self) -> dict[str, object]:
        """Phase ("idle", "spiral_in", "spiral_out"), handedness, turn (rad) and travel
        (m) of the manoeuvre so far, and a fraction 0..1 of what a detection needs."""
        turn_in = sum(abs(c.dth) for c in self._in)
        outward = self._after[self._m :] if self._m is not None else []
        turn_out = sum(abs(c.dth) for c in outward)
        travel = sum(c.travel for c in self._in) + sum(c.travel for c in self._after)
        if self._phase == SPIRAL_OUT:
            phase = SPIRAL_OUT
            fraction = 0.5 + 0.5 * min(1.0, turn_out / max(self._half, 2 * self._need - turn_in))
        elif self._in and turn_in >= 0.5 * math.pi:
            phase = SPIRAL_IN
            fraction = 0.5 * min(1.0, turn_in / self._half)
        else:
            return {
                "phase": IDLE,
                "handedness": None,
                "turn_rad": 0.0,
                "travel_m": 0.0,
                "fraction": 0.0,
            }
        return {
            "phase": phase,
            "handedness": _handedness(self._h),
            "turn_rad": turn_in + turn_out,
            "travel_m": travel,
            "fraction": fraction,
        }

    # ------------------------------------------------------------------ phases

    def _reset(self) -> None:
        self._phase = IDLE
        self._in: list[_Chunk] = []  # the inward half (candidate)
        self._after: list[_Chunk] = []  # after the inward half: swing over, outward half
        self._m: int | None = None  # where the outward half starts in _after
        self._h = 0  # turn sign of the inward half
        self._dir = 0  # travel direction
        self._r_lo = math.inf  # running minimum radius of the inward half
        self._r_hi = 0.0  # running maximum radius of the outward half

    def _turning(self, c: _Chunk) -> bool:
        return (
            c.direction != 0
            and c.speed <= self.th.max_speed
            and self.th.min_radius <= c.radius <= self.th.max_radius
        )

    def _on_chunk(self, c: _Chunk) -> Detection | None:
        if self._phase == SPIRAL_OUT:
            return self._outward(c)
        self._inward(c)
        return None

    def _pause(self) -> Detection | None:
        found = self._finish() if self._phase == SPIRAL_OUT else None
        self._reset()
        return found

    def _start(self, c: _Chunk) -> None:
        """Begin a new inward candidate with chunk c, or go idle."""
        self._reset()
        if self._turning(c):
            self._phase, self._in = SPIRAL_IN, [c]
            self._h, self._dir, self._r_lo = c.sign, c.direction, c.radius

    def _inward(self, c: _Chunk) -> None:
        if (
            self._in
            and self._turning(c)
            and c.sign == self._h
            and c.direction == self._dir
            and c.radius <= self._r_lo * (1.0 + self.th.radius_tolerance)
        ):
            self._in.append(c)
            self._r_lo = min(self._r_lo, c.radius)
            if len(self._in) > _MAX_CHUNKS:
                del self._in[0]
            return
        start = _best_start(self._in, self._h, self._half, self.th) if self._in else None
        if start is None:
            self._start(c)
            return
        self._in = self._in[start:]
        self._phase, self._after, self._m = SPIRAL_OUT, [], None
        self._outward(c)

    def _outward(self, c: _Chunk) -> Detection | None:
        if c.direction != self._dir or c.speed > self.th.max_speed:
            return self._end(c)
        self._after.append(c)
        if len(self._after) > _MAX_CHUNKS:  # circling outwards for hours: close it here
            return self._end(c)
        in_swing = sum(a.travel for a in self._after) <= self.th.max_reversal_travel
        other_way = self._turning(c) and c.sign == -self._h
        swinging = other_way and in_swing and c.radius < self._after[self._m or 0].radius
        if self._m is None or swinging:  # the steering swings over to the tightest turn
            if other_way:
                self._m, self._r_hi = len(self._after) - 1, c.radius
                return None
            return None if in_swing else self._end(c)
        if other_way and c.radius >= self._r_hi / (1.0 + self.th.radius_tolerance):
            self._r_hi = max(self._r_hi, c.radius)
            return None
        return None if in_swing else self._end(c)

    def _end(self, c: _Chunk) -> Detection | None:
        """The outward run broke at chunk c: complete the manoeuvre or start again at c."""
        if self._after and self._after[-1] is c:
            self._after.pop()
        found = self._finish()
        self._start(c)
        return found

    def _finish(self) -> Detection | None:
        if self._m is None:
            return None
        outward = self._after[self._m :]
        back = _best_start(outward[::-1], -self._h, self._half, self.th)
        if back is None:
            return None
        outward = outward[: len(outward) - back]
        chunks = self._in + self._after[: self._m] + outward
        travel = sum(c.travel for c in chunks)
        turn_in = sum(max(self._h * c.dth, 0.0) for c in self._in)
        turn_out = sum(max(-self._h * c.dth, 0.0) for c in outward)
        if travel < self.th.min_travel or turn_in + turn_out < 2 * self._need:
            return None
        return Detection(
            start_ns=self._in[0].t0,
            end_ns=outward[-1].t1,
            handedness=_handedness(self._h),
            turn_in=turn_in,
            turn_out=turn_out,
            travel=travel,
            direction=self._dir,
        )


def _best_start(chunks: list[_Chunk], sign: int, need: float, th: DetectorSection) -> int | None:
    """The earliest start from which the chunks are a complete inward half turning the
    ``sign`` way, or None."""
    travel = np.array([c.travel for c in chunks])
    turn = np.maximum(sign * np.array([c.dth for c in chunks]), 0.0)
    suffix = np.cumsum(turn[::-1])[::-1]
    for k in np.flatnonzero(suffix >= need):
        if _inward_half(travel[k:], turn[k:], th):
            return int(k)
    return None


def _inward_half(travel: np.ndarray, turn: np.ndarray, th: DetectorSection) -> bool:
    """Whether the radius falls by the ratio from the first to the last eighth of the turn,
    and steadily: in every eighth."""
    cum = np.cumsum(turn)
    frac = (cum - 0.5 * turn) / cum[-1]

    def radius(a: float, b: float) -> float:
        sel = (frac >= a) & (frac < b)
        rot = turn[sel].sum()
        return float(travel[sel].sum() / rot) if rot > 0 else math.nan

    r = [radius(i / _SLICES, (i + 1) / _SLICES) for i in range(_SLICES)]
    if not r[0] >= th.min_radius_ratio * r[-1]:
        return False
    return all(r[i + 1] <= r[i] * (1.0 - th.min_steady_change) for i in range(_SLICES - 1))
