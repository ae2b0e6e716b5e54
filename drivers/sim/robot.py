"""True kinematics of the virtual robot: poses and true joint positions from commands."""

from __future__ import annotations

import numpy as np

# The simulated car's rear track (m), for the two rear wheels' encoders of
# ``ackermann_dual``; not a calibrated parameter (the model uses the wheels' mean).
REAR_TRACK = 0.5


def drive(
    model: str,
    true: dict[str, float],
    dt: float,
    speed: np.ndarray,
    curvature: np.ndarray,
    lateral: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Poses (N, 3) and true joints (N, J) for speed/curvature commands at step dt.

    ``lateral`` (m/s, + = left) is the body's sideways speed, for models that can move
    sideways (mecanum); the rotation rate is speed * curvature. Joints in the model's
    roles' order; wheels cumulative (rad), a steering joint its real angle (rad):
    tricycle, tricycle_asymmetric, ackermann (wheel, steering); ackermann_dual (rear left,
    rear right, steering); differential (left, right); skid_steer (front left, rear left,
    front right, rear right); mecanum (front left, front right, rear left, rear right).
    """
    omega = speed * curvature
    side = np.zeros_like(speed) if lateral is None else lateral
    if model != "mecanum" and np.any(side != 0.0):
        raise ValueError(f"a {model} robot cannot move sideways")
    if model in ("tricycle", "tricycle_asymmetric"):
        steer = np.arctan(true["wheelbase"] * curvature)
        wheel_rate = speed / np.cos(steer) / (0.5 * true["wheel_diameter"])
        joints = np.column_stack((_cumulative(wheel_rate, dt), steer))
    elif model in ("ackermann", "ackermann_dual"):
        steer = np.arctan(true["wheelbase"] * curvature)
        radius = 0.5 * true["wheel_diameter"]
        if model == "ackermann":
            joints = np.column_stack((_cumulative(speed / radius, dt), steer))
        else:
            left = (speed - omega * 0.5 * REAR_TRACK) / radius
            right = (speed + omega * 0.5 * REAR_TRACK) / radius
            joints = np.column_stack((_cumulative(left, dt), _cumulative(right, dt), steer))
    elif model == "differential":
        half = 0.5 * true["wheel_separation"]
        left = (speed - omega * half) / true["wheel_radius_left"]
        right = (speed + omega * half) / true["wheel_radius_right"]
        joints = np.column_stack((_cumulative(left, dt), _cumulative(right, dt)))
    elif model == "skid_steer":
        half = 0.5 * true["effective_track"]
        left = _cumulative((speed - omega * half) / true["wheel_radius_left"], dt)
        right = _cumulative((speed + omega * half) / true["wheel_radius_right"], dt)
        joints = np.column_stack((left, left, right, right))  # each side's wheels chained
    elif model == "mecanum":
        r, k = true["wheel_radius"], true["half_length_plus_width"]
        vy = side / true.get("lateral_scale", 1.0)  # what the wheels must do for it
        rates = (
            speed - vy - k * omega,  # front left
            speed + vy + k * omega,  # front right
            speed + vy - k * omega,  # rear left
            speed - vy + k * omega,  # rear right
        )
        joints = np.column_stack([_cumulative(w / r, dt) for w in rates])
    else:
        raise ValueError(f"the simulator has no model {model!r}")
    theta = _cumulative(omega, dt)
    # Each step moves along the heading at its middle (second-order exact); a heading
    # lagging by half a step would act like a lever arm of speed * dt / 2.
    heading = 0.5 * (theta[1:] + theta[:-1])
    step = 0.5 * (speed[1:] + speed[:-1]) * dt
    sideways = 0.5 * (side[1:] + side[:-1]) * dt
    c, s = np.cos(heading), np.sin(heading)
    x = np.concatenate(([0.0], np.cumsum(step * c - sideways * s)))
    y = np.concatenate(([0.0], np.cumsum(step * s + sideways * c)))
    return np.column_stack((x, y, theta)), joints


def _cumulative(rate: np.ndarray, dt: float) -> np.ndarray:
    """Trapezoidal integral of a rate, starting at 0."""
    return np.concatenate(([0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * dt)))
