"""True kinematics of the virtual robot: poses and true joint positions from commands."""

from __future__ import annotations

import numpy as np


def drive(
    model: str, true: dict[str, float], dt: float, speed: np.ndarray, curvature: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Poses (N, 3) and true joints (N, 2) for speed/curvature commands at step dt.

    Joints: tricycle (wheel angle, real steering angle); differential (left, right angle).
    """
    omega = speed * curvature
    if model == "tricycle":
        steer = np.arctan(true["wheelbase"] * curvature)
        wheel_rate = speed / np.cos(steer) / (0.5 * true["wheel_diameter"])
        joints = np.column_stack((_cumulative(wheel_rate, dt), steer))
    elif model == "differential":
        half = 0.5 * true["wheel_separation"]
        left = (speed - omega * half) / true["wheel_radius_left"]
        right = (speed + omega * half) / true["wheel_radius_right"]
        joints = np.column_stack((_cumulative(left, dt), _cumulative(right, dt)))
    else:
        raise ValueError(f"the simulator has no model {model!r}")
    theta = _cumulative(omega, dt)
    # Each step moves along the heading at its middle (second-order exact); a heading
    # lagging by half a step would act like a lever arm of speed * dt / 2.
    heading = 0.5 * (theta[1:] + theta[:-1])
    step = 0.5 * (speed[1:] + speed[:-1]) * dt
    x = np.concatenate(([0.0], np.cumsum(step * np.cos(heading))))
    y = np.concatenate(([0.0], np.cumsum(step * np.sin(heading))))
    return np.column_stack((x, y, theta)), joints


def _cumulative(rate: np.ndarray, dt: float) -> np.ndarray:
    """Trapezoidal integral of a rate, starting at 0."""
    return np.concatenate(([0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * dt)))
