"""The calibration manoeuvre as commands: speed and curvature over time.

A clockwise spiral inwards (radius r_max -> r_min), then without stopping a
counter-clockwise spiral outwards; curvature changes at a limited rate, as a steering
actuator would do it, and the robot starts and stops smoothly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Spiral:
    r_max: float = 3.0
    r_min: float = 0.8
    turns: float = 1.58
    speed: float = 0.25
    accel_time: float = 2.0
    still_time: float = 1.0
    max_curvature_rate: float = 0.8  # 1/m per s
    straight: bool = False  # a straight-line drive of the same length, for tests


def commands(spiral: Spiral, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Times, speed (m/s) and curvature (1/m) at the simulation rate."""
    total_angle = 2 * np.pi * spiral.turns
    times, speeds, curvs = [], [], []
    t, psi, phase, kappa = 0.0, 0.0, 0, -1.0 / spiral.r_max
    if spiral.straight:
        kappa = 0.0
    length = 2 * total_angle * 0.5 * (spiral.r_max + spiral.r_min)
    travelled, stopping_from = 0.0, None
    while True:
        moving_t = t - spiral.still_time
        if moving_t < 0:
            v = 0.0
        elif stopping_from is None:
            v = spiral.speed * min(1.0, moving_t / spiral.accel_time)
        else:
            v = spiral.speed * max(0.0, 1.0 - (t - stopping_from) / spiral.accel_time)
        if spiral.straight:
            target = 0.0
        else:
            frac = min(psi / total_angle, 1.0)
            if phase == 0:
                target = -1.0 / (spiral.r_max - (spiral.r_max - spiral.r_min) * frac)
            else:
                target = 1.0 / (spiral.r_min + (spiral.r_max - spiral.r_min) * frac)
        step = spiral.max_curvature_rate * dt
        kappa += np.clip(target - kappa, -step, step)
        times.append(t)
        speeds.append(v)
        curvs.append(kappa)
        psi += v * abs(kappa) * dt
        travelled += v * dt
        if phase == 0 and (psi >= total_angle or (spiral.straight and travelled > length / 2)):
            phase, psi = 1, 0.0
        elif (
            stopping_from is None
            and phase == 1
            and (psi >= total_angle or (spiral.straight and travelled > length))
        ):
            stopping_from = t
        elif stopping_from is not None and v <= 0.0 and t - stopping_from > spiral.accel_time + 1:
            break
        t += dt
    return np.array(times), np.array(speeds), np.array(curvs)
