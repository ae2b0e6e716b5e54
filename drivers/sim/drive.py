"""Drives made of legs (straights, arcs, spirals, strafes, stops) as motion commands.

A ``Drive`` is a sequence of legs; ``commands(drive, dt)`` turns it into times, speed
(m/s, negative = reverse), curvature (1/m, positive = turning left when driving
forward) and lateral speed (m/s, + = to the left; only holonomic robots, from ``Strafe``
legs and swaying spirals, else zero) at step ``dt``. Speed changes with a limited
acceleration and curvature at a limited rate, as the actuators would do it; the drive
starts and ends at rest. Builders below make the calibration manoeuvre and the drives
the detector must not mistake for it.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from contract.choices import STOP_PAUSE
from contract.params import model_params

CW, CCW = "cw", "ccw"


@dataclass(frozen=True)
class Straight:
    """Drive ``length`` m (> 0) straight; a negative speed drives in reverse."""

    length: float
    speed: float = 0.25


@dataclass(frozen=True)
class Arc:
    """An arc of ``radius`` m through ``angle`` rad of path; the sign of angle is the
    sign of the curvature (+ = left when driving forward)."""

    radius: float
    angle: float
    speed: float = 0.25


@dataclass(frozen=True)
class Spiral:
    """Radius from ``r_start`` to ``r_end`` linearly in the turned angle over ``turns``;
    direction +1 = counter-clockwise (left), -1 = clockwise (when driving forward)."""

    r_start: float
    r_end: float
    turns: float
    direction: int = -1
    speed: float = 0.25
    # A holonomic robot sways sideways meanwhile: peak lateral speed as a share of |speed|,
    # one sine period every ``sway_period`` m of travel (0: no sway).
    sway: float = 0.0
    sway_period: float = 2.0


@dataclass(frozen=True)
class Strafe:
    """Move ``length`` m (> 0) sideways without turning (holonomic robots only);
    speed + = to the left."""

    length: float
    speed: float = 0.2


@dataclass(frozen=True)
class Stop:
    """Brake to rest, then stand still ``seconds`` (the steering holds its angle)."""

    seconds: float = 1.0


Leg = Straight | Arc | Spiral | Strafe | Stop


def reverse(length: float, speed: float = 0.25) -> Straight:
    """A straight in reverse."""
    return Straight(length, -abs(speed))


@dataclass(frozen=True)
class Drive:
    """Legs driven one after the other without stopping in between (unless a Stop)."""

    legs: tuple[Leg, ...]
    still_time: float = 1.0  # at rest before the first and after the last leg (s)
    accel: float = 0.2  # m/s^2
    max_curvature_rate: float = 0.8  # 1/m per s

    def then(self, *others: Drive | Leg) -> Drive:
        """This drive followed by other drives' legs or single legs."""
        legs = list(self.legs)
        for o in others:
            legs.extend(o.legs if isinstance(o, Drive) else (o,))
        return Drive(tuple(legs), self.still_time, self.accel, self.max_curvature_rate)

    def describe(self) -> list[dict]:
        """The legs as JSON-ready dicts with their kind."""
        return [{"leg": type(leg).__name__, **asdict(leg)} for leg in self.legs]


@dataclass(frozen=True)
class Commands:
    """Commands at a fixed step; ``leg_times`` [k] = (start, end) of leg k in s."""

    t: np.ndarray
    speed: np.ndarray
    curvature: np.ndarray
    leg_times: list[tuple[float, float]] = field(default_factory=list)
    lateral: np.ndarray | None = None  # m/s, + = left; None: all zero

    @property
    def sideways(self) -> np.ndarray:
        """The lateral speed, zeros when there is none."""
        return np.zeros_like(self.speed) if self.lateral is None else self.lateral

    def poses(self) -> np.ndarray:
        """The commanded path (N, 3): x, y, heading from the origin (midpoint steps)."""
        dt = float(self.t[1] - self.t[0]) if len(self.t) > 1 else 0.0
        omega = self.speed * self.curvature
        theta = np.concatenate(([0.0], np.cumsum(0.5 * (omega[1:] + omega[:-1]) * dt)))
        heading = 0.5 * (theta[1:] + theta[:-1])
        c, s = np.cos(heading), np.sin(heading)
        step = 0.5 * (self.speed[1:] + self.speed[:-1]) * dt
        side = 0.5 * (self.sideways[1:] + self.sideways[:-1]) * dt
        x = np.concatenate(([0.0], np.cumsum(step * c - side * s)))
        y = np.concatenate(([0.0], np.cumsum(step * s + side * c)))
        return np.column_stack((x, y, theta))


def _lateral(leg: Leg, s: float) -> float:
    """Target lateral speed of a moving leg after travel ``s`` along it."""
    if isinstance(leg, Strafe):
        return leg.speed
    if isinstance(leg, Spiral) and leg.sway:
        return leg.sway * abs(leg.speed) * math.sin(2 * math.pi * s / leg.sway_period)
    return 0.0


def _target(leg: Leg, s: float, psi: float, k: float) -> tuple[float, float, bool]:
    """Target speed and curvature of a moving leg, and whether it is done, given the
    signed travel ``s`` along the leg's direction (sideways for a strafe), the path angle
    ``psi`` so far and the curvature ``k`` now."""
    if isinstance(leg, Strafe):
        return 0.0, k, s >= leg.length
    if isinstance(leg, Straight):
        return leg.speed, 0.0, s >= leg.length
    if isinstance(leg, Arc):
        return leg.speed, math.copysign(1.0 / leg.radius, leg.angle), psi >= abs(leg.angle)
    if isinstance(leg, Spiral):
        total = 2 * math.pi * leg.turns
        frac = min(psi / total, 1.0)
        r = leg.r_start + (leg.r_end - leg.r_start) * frac
        return leg.speed, leg.direction / r, psi >= total
    raise TypeError(f"not a moving leg: {leg!r}")


def commands(drive: Drive, dt: float) -> Commands:
    """Times (s, from 0), speed (m/s) and curvature (1/m) for the drive at step ``dt``."""
    ts: list[float] = []
    vs: list[float] = []
    ks: list[float] = []
    us: list[float] = []
    state = {"t": 0.0, "v": 0.0, "k": 0.0, "u": 0.0}
    dv, dk = drive.accel * dt, drive.max_curvature_rate * dt

    def step(v_target: float, k_target: float, u_target: float = 0.0) -> tuple[float, ...]:
        """Record one step; the increments of travel, path angle and sideways travel."""
        ts.append(state["t"])
        vs.append(state["v"])
        ks.append(state["k"])
        us.append(state["u"])
        ds, dpsi = state["v"] * dt, abs(state["v"] * state["k"]) * dt
        du = state["u"] * dt
        state["v"] += float(np.clip(v_target - state["v"], -dv, dv))
        state["k"] += float(np.clip(k_target - state["k"], -dk, dk))
        state["u"] += float(np.clip(u_target - state["u"], -dv, dv))
        state["t"] += dt
        return ds, dpsi, du

    def rest(seconds: float) -> None:
        while abs(state["v"]) > 0.0 or abs(state["u"]) > 0.0:
            step(0.0, state["k"])
        end = state["t"] + seconds
        while state["t"] < end - 1e-9:
            step(0.0, state["k"])

    leg_times = []
    rest(drive.still_time)
    for leg in drive.legs:
        start = state["t"]
        if isinstance(leg, Stop):
            rest(leg.seconds)
        else:
            sign = 1.0 if leg.speed >= 0 else -1.0
            s = psi = 0.0
            while True:
                v_target, k_target, done = _target(leg, s, psi, state["k"])
                if done:
                    break
                ds, dpsi, du = step(v_target, k_target, _lateral(leg, s))
                s += sign * (du if isinstance(leg, Strafe) else ds)
                psi += dpsi
        leg_times.append((start, state["t"]))
    rest(drive.still_time)
    step(0.0, state["k"])
    lateral = np.array(us) if any(us) else None
    return Commands(np.array(ts), np.array(vs), np.array(ks), leg_times, lateral)


# ----------------------------------------------------------------------------- builders


def direction_of(handedness: str) -> int:
    """+1 for counter-clockwise, -1 for clockwise."""
    if handedness not in (CW, CCW):
        raise ValueError(f"handedness must be {CW!r} or {CCW!r}, got {handedness!r}")
    return 1 if handedness == CCW else -1


def calibration_legs(
    r_max: float = 3.0,
    r_min: float = 0.8,
    turns: float = 1.58,
    speed: float = 0.25,
    handedness: str = CW,
) -> tuple[Spiral, Spiral]:
    """The calibration pair: inwards one way, then at once outwards the other way."""
    d = direction_of(handedness)
    return (Spiral(r_max, r_min, turns, d, speed), Spiral(r_min, r_max, turns, -d, speed))


def calibration_manoeuvre(
    r_max: float = 3.0,
    r_min: float = 0.8,
    turns: float = 1.58,
    speed: float = 0.25,
    handedness: str = CW,
) -> Drive:
    """The calibration manoeuvre from rest to rest."""
    return Drive(calibration_legs(r_max, r_min, turns, speed, handedness))


def with_stops(leg: Spiral, stops: int, pause: float) -> tuple[Spiral | Stop, ...]:
    """A spiral leg cut into ``stops`` + 1 equal turns, with a ``pause`` s stop between
    (no stops: the leg itself)."""
    if stops <= 0:
        return (leg,)
    n = stops + 1
    radii = [leg.r_start + (leg.r_end - leg.r_start) * i / n for i in range(n)] + [leg.r_end]
    out: list[Spiral | Stop] = []
    for i in range(n):
        if i:
            out.append(Stop(pause))
        out.append(replace(leg, r_start=radii[i], r_end=radii[i + 1], turns=leg.turns / n))
    return tuple(out)


def model_manoeuvre(
    model: str,
    r_max: float = 3.0,
    r_min: float = 0.8,
    turns: float = 1.58,
    speed: float = 0.25,
    handedness: str = CW,
    stops: int = 0,
    pause: float = STOP_PAUSE,
) -> Drive:
    """The manoeuvre that makes model ``model``'s parameters observable, from its table in
    ``contract.params``: the spiral pair, swaying sideways for a holonomic robot, and
    for a model that differs by direction, after a short stop, the pair retraced in
    reverse gear (inwards again, then outwards: a second pair, on the same floor).

    ``stops``: short stops of ``pause`` s in the inward spiral (:func:`with_stops`), and one
    where it turns outwards (the detector takes a stop in the outward half for the end).
    Each start and stop gives the clock offset between laser and encoders a pair of its
    own; at a steady speed both ends of a pair move alike and say next to nothing about it
    (bench/time_offset.py)."""
    plan = model_params(model).manoeuvre
    pair = tuple(
        replace(leg, sway=plan.sway, sway_period=plan.sway_period)
        for leg in calibration_legs(r_max, r_min, turns, speed, handedness)
    )

    def cut(spirals: tuple[Spiral, ...]) -> tuple[Leg, ...]:
        inward, outward = spirals
        return spirals if stops <= 0 else (*with_stops(inward, stops, pause), Stop(pause), outward)

    legs: tuple[Leg, ...] = cut(pair)
    if plan.reverse:  # back along the same path: the pair retraced in reverse gear
        back = tuple(
            replace(leg, r_start=leg.r_end, r_end=leg.r_start, speed=-abs(speed))
            for leg in pair[::-1]
        )
        legs += (Stop(1.0),) + cut(back)
    return Drive(legs)


def straight_drive(length: float = 30.0, speed: float = 0.25) -> Drive:
    return Drive((Straight(length, speed),))


def shunting(length: float = 2.0, times: int = 6, speed: float = 0.25) -> Drive:
    """Back and forth along a line ``times`` times, turning the wheel a little each way."""
    legs: list[Leg] = []
    for k in range(times):
        sign = 1.0 if k % 2 == 0 else -1.0
        legs.append(Arc(2.0, sign * 0.3 * length / 2.0, speed * sign))
        legs.append(Straight(length / 2, speed * sign))
    return Drive(tuple(legs))


def circles(radius: float = 1.5, turns: float = 3.0, speed: float = 0.25, direction: int = 1):
    """Circles one way at a constant radius."""
    return Drive((Arc(radius, direction * 2 * math.pi * turns, speed),))


def figure_eight(radius: float = 1.5, loops: int = 2, speed: float = 0.25) -> Drive:
    """Loops at a constant radius alternately left and right."""
    legs = []
    for _ in range(loops):
        legs.append(Arc(radius, 2 * math.pi, speed))
        legs.append(Arc(radius, -2 * math.pi, speed))
    return Drive(tuple(legs))


def ordinary_route(seed: int, legs: int = 16, max_speed: float = 0.8) -> Drive:
    """A random route as in a building: straights between turns of at most ~135 deg,
    with stops and short reverses; it begins and ends with a straight."""
    rng = np.random.default_rng(seed)
    out: list[Leg] = [Straight(float(rng.uniform(1.0, 4.0)), float(rng.uniform(0.15, max_speed)))]
    for _ in range(legs):
        speed = float(rng.uniform(0.15, max_speed))
        kind = rng.choice(["turn", "straight", "stop", "reverse"], p=[0.4, 0.35, 0.15, 0.1])
        if kind == "turn":
            angle = float(rng.uniform(0.4, 2.4)) * float(rng.choice((-1.0, 1.0)))
            out.append(Arc(float(rng.uniform(0.6, 4.0)), angle, speed))
            out.append(Straight(float(rng.uniform(1.0, 6.0)), speed))
        elif kind == "straight":
            out.append(Straight(float(rng.uniform(1.0, 8.0)), speed))
        elif kind == "stop":
            out.append(Stop(float(rng.uniform(0.5, 5.0))))
        else:
            out.append(reverse(float(rng.uniform(0.5, 2.0)), min(speed, 0.3)))
            out.append(Straight(float(rng.uniform(1.0, 3.0)), speed))
    out.append(Straight(float(rng.uniform(1.0, 4.0)), float(rng.uniform(0.15, max_speed))))
    return Drive(tuple(out))


def ordinary_loop(speed: float = 0.35, direction: int = 1) -> Drive:
    """One loop of everyday driving that still excites every parameter (about 55 s at
    0.35 m/s): shunting, a full circle of 2 m and one of 1.2 m radius, both one way
    (``direction``), and straights in between; no spiral, so never the manoeuvre."""
    legs: list[Leg] = [*shunting(1.6, 4, speed).legs, Straight(2.0, speed)]
    legs += [Arc(2.0, direction * 2 * math.pi, speed), Straight(1.5, speed)]
    legs += [Arc(1.2, direction * 2 * math.pi, speed), Straight(1.5, speed)]
    return Drive(tuple(legs))


def ordinary_driving(loops: int = 3, speed: float = 0.35, direction: int = 1) -> Drive:
    """``loops`` ordinary loops one after the other (see ``ordinary_loop``)."""
    loop = ordinary_loop(speed, direction)
    return Drive(tuple(leg for _ in range(loops) for leg in loop.legs))


def slow_driving(length: float = 6.0, speed: float = 0.05) -> Drive:
    """Creeping back and forth along a line at ``speed`` (a robot docking, say)."""
    return Drive((Straight(length / 2, speed), reverse(length / 2, speed)))


def standing_still(seconds: float = 60.0) -> Drive:
    """Parked for ``seconds``."""
    return Drive((Stop(seconds),))
