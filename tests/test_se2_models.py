"""Planar transforms, the conjugation identity, odometry integration and every model."""

from __future__ import annotations

import math

import numpy as np
import pytest

from calib.models import MODELS, get_model
from calib.odometry import Odometry, integrate
from contract.se2 import compose, conjugate, from_matrix, inverse, relative, to_matrix, wrap

rng = np.random.default_rng(7)


def random_poses(n: int) -> np.ndarray:
    return np.column_stack((rng.normal(0, 2, (n, 2)), rng.uniform(-np.pi, np.pi, n)))


def test_compose_inverse_round_trip():
    a, b = random_poses(50), random_poses(50)
    back = compose(inverse(a), compose(a, b))
    np.testing.assert_allclose(back[:, :2], b[:, :2], atol=1e-12)
    np.testing.assert_allclose(wrap(back[:, 2] - b[:, 2]), 0, atol=1e-12)


def test_matrix_round_trip_matches_compose():
    a, b = random_poses(1)[0], random_poses(1)[0]
    m = to_matrix(a) @ to_matrix(b)
    np.testing.assert_allclose(
        from_matrix(m), compose(a, b) * [1, 1, 0] + [0, 0, wrap(a[2] + b[2])]
    )


def test_conjugation_identity_laser_and_robot_motions_agree():
    """T_R(i,j) = X T_L(i,j) X^-1 when laser poses are robot poses times X."""
    x = np.array([0.19, -0.01, math.radians(3)])
    robot = random_poses(20)
    laser = compose(robot, np.broadcast_to(x, robot.shape))
    t_laser = relative(laser[:-1], laser[1:])
    t_robot = relative(robot[:-1], robot[1:])
    got = conjugate(x, t_laser)
    np.testing.assert_allclose(got[:, :2], t_robot[:, :2], atol=1e-12)
    np.testing.assert_allclose(wrap(got[:, 2] - t_robot[:, 2]), 0, atol=1e-12)


def test_integrate_a_circle_closes():
    n = 1000
    dth = np.full(n, 2 * np.pi / n)
    r = 2.0
    chord = 2 * r * np.sin(dth / 2)
    poses = integrate(chord * np.cos(dth / 2), chord * np.sin(dth / 2), dth)
    np.testing.assert_allclose(poses[-1, :2], [0, 0], atol=1e-9)
    assert abs(np.max(poses[:, 1]) - 2 * r) < 1e-3


TRICYCLE = {
    "wheel_diameter": 0.15,
    "wheelbase": 0.6,
    "steering_offset": -1.0,
    "steering_scale": 1.0,
}
DIFFERENTIAL = {"wheel_radius_left": 0.07, "wheel_radius_right": 0.08, "wheel_separation": 0.4}


def test_tricycle_straight_and_turning():
    m = get_model("tricycle")
    q0 = np.array([[0.0, 1.0], [0.0, 1.0 + math.radians(30)]])  # measured = real - offset
    q1 = q0 + [[2.0, 0.0], [2.0, 0.0]]
    dx, dy, dth = m.increments(q0, q1, TRICYCLE)
    assert dx[0] == pytest.approx(0.15)  # straight: D/2 * dphi
    assert dy[0] == pytest.approx(0.0) and dth[0] == pytest.approx(0.0)
    a = math.radians(30)
    assert dth[1] == pytest.approx(math.sin(a) / 0.6 * 0.15)
    assert math.hypot(dx[1], dy[1]) == pytest.approx(math.cos(a) * 0.15)


def test_tricycle_steering_scale():
    m = get_model("tricycle")
    p = dict(TRICYCLE, steering_scale=2.0, steering_offset=0.0)
    dx, dy, dth = m.increments(np.array([[0.0, 0.1]]), np.array([[1.0, 0.1]]), p)
    assert dth[0] == pytest.approx(math.sin(0.2) / 0.6 * 0.075)


def test_differential_rotation_in_place_and_straight():
    m = get_model("differential")
    q0 = np.zeros((2, 2))
    q1 = np.array([[-1.0 / 0.07, 1.0 / 0.08], [1.0 / 0.07, 1.0 / 0.08]])
    dx, dy, dth = m.increments(q0, q1, DIFFERENTIAL)
    assert dx[0] == pytest.approx(0.0, abs=1e-12) and dth[0] == pytest.approx(2.0 / 0.4)
    assert dx[1] == pytest.approx(1.0) and dth[1] == pytest.approx(0.0, abs=1e-12)


def model_inputs(name: str) -> tuple[dict[str, float], np.ndarray]:
    """Parameters and 250 joint samples (every 0.04 s) of a smooth drive for each model:
    wheels rolling forwards at varying rates, a steering joint swinging both ways."""
    from tests.test_geometries import PARAMS

    t = np.arange(0, 10, 0.04)
    wheel = np.cumsum(np.full(t.size, 0.2))
    steer = 0.3 * np.sin(t)
    other = np.cumsum(0.2 + 0.05 * np.sin(t))
    q = {
        "tricycle": (wheel, steer),
        "tricycle_asymmetric": (wheel, steer),
        "ackermann": (wheel, steer),
        "ackermann_dual": (wheel, other, steer),
        "differential": (wheel, other),
        "skid_steer": (wheel, wheel, other, other),
        "mecanum": (wheel, other, wheel + 0.1 * np.sin(t), other),
    }[name]
    p = {**PARAMS, **TRICYCLE, **DIFFERENTIAL}
    if name.startswith("ackermann"):  # a car steers less than the reference tricycle
        p["steering_offset"] = 0.0
    return p, np.column_stack(q)


@pytest.mark.parametrize("name", sorted(MODELS))
def test_every_model_partial_steps_compose_to_the_full_step(name):
    """poses_at at a joint sample equals the integrated pose there; halves compose."""
    m = get_model(name)
    p, q = model_inputs(name)
    t = np.arange(0, 10, 0.04)
    odo = Odometry(m, t, q)
    samples = odo.sample_poses(p)
    np.testing.assert_allclose(odo.poses_at(t[5:50], p), samples[5:50], atol=1e-12)
    # Half a step, then the model's increment over the other half, lands on the next sample
    # (up to the arc's third-order term, d * dth^2 / 8 < 1e-6 m here: a wrong interpolation
    # or composition order is off by about a step, 1e-2 m); the half step is about half the way.
    mid = odo.poses_at(t[:-1] + 0.02, p)
    q_mid = 0.5 * (q[:-1] + q[1:])
    second = np.stack(m.increments(q_mid, q[1:], p), axis=-1)
    np.testing.assert_allclose(compose(mid, second)[:, :2], samples[1:, :2], atol=1e-6)
    np.testing.assert_allclose(wrap(compose(mid, second)[:, 2] - samples[1:, 2]), 0, atol=1e-6)
    half = np.hypot(*(mid[:, :2] - samples[:-1, :2]).T)
    full = np.hypot(*(samples[1:, :2] - samples[:-1, :2]).T)
    np.testing.assert_allclose(half, 0.5 * full, rtol=0.02)  # tricycle: steering moves
    assert len(m.joint_roles) == q.shape[1]


def test_unknown_model_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown model 'omni'"):
        get_model("omni")


def test_parameter_units_come_from_the_models():
    from contract.params import human_unit, is_angle

    assert is_angle("laser_yaw") and is_angle("steering_offset") and not is_angle("wheelbase")
    assert human_unit("laser_yaw")[1] == "deg" and human_unit("wheel_separation") == (1e3, "mm")
    assert human_unit("time_offset") == (1e3, "ms")


@pytest.mark.parametrize("name", sorted(MODELS))
def test_every_model_sample_poses_kept_only_while_its_parameters_stay(name):
    """The last integration is given again for the same model parameters (a laser or clock
    parameter changed), and never once any of the model's own parameters moves."""
    m = get_model(name)
    p, q = model_inputs(name)
    odo = Odometry(m, np.arange(0, 10, 0.04), q)
    first = odo.sample_poses(p)
    assert not first.flags.writeable  # kept: callers cannot change it
    others = {**p, "laser_x": p.get("laser_x", 0.0) + 0.1, "time_offset": 0.01}
    assert odo.sample_poses(others) is first
    for info in m.parameters:
        moved = {**p, info.name: p[info.name] * 1.01 + 1e-3}
        fresh = Odometry(m, odo.times, q).sample_poses(moved)
        again = odo.sample_poses(moved)
        np.testing.assert_array_equal(again, fresh)
        assert again is not first, info.name  # integrated again, not the kept one
        odo.sample_poses(p)
