"""Euler angles (xyz rule) against scipy and against quaternion integration."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from orientation_estimator.core.kinematics import euler as eu
from orientation_estimator.core.rotation import quat_angle_between, quat_derivative


def test_matrix_is_earth_to_body_zyx(rng):
    for _ in range(50):
        e = rng.uniform([-3, -1.5, -3], [3, 1.5, 3])
        R_wb = Rotation.from_euler('ZYX', [e[2], e[1], e[0]]).as_matrix()
        assert np.allclose(eu.euler_to_matrix(e), R_wb.T, atol=1e-12)


def test_slide_product_form(rng):
    phi, theta, psi = rng.uniform(-1, 1, size=3)

    def qx(a):
        return np.array([[1, 0, 0], [0, math.cos(a), math.sin(a)], [0, -math.sin(a), math.cos(a)]])

    def qy(a):
        return np.array([[math.cos(a), 0, -math.sin(a)], [0, 1, 0], [math.sin(a), 0, math.cos(a)]])

    def qz(a):
        return np.array([[math.cos(a), math.sin(a), 0], [-math.sin(a), math.cos(a), 0], [0, 0, 1]])

    assert np.allclose(eu.euler_to_matrix([phi, theta, psi]), qx(phi) @ qy(theta) @ qz(psi))


def test_roundtrips(rng):
    for _ in range(100):
        e = rng.uniform([-3, -1.5, -3], [3, 1.5, 3])
        assert np.allclose(eu.euler_from_matrix(eu.euler_to_matrix(e)), e, atol=1e-10)
        assert np.allclose(eu.euler_from_quat(eu.euler_to_quat(e)), e, atol=1e-10)


def test_gimbal_lock_keeps_the_rotation():
    for theta in (math.pi / 2, -math.pi / 2):
        e = np.array([0.4, theta, 1.1])
        back = eu.euler_from_matrix(eu.euler_to_matrix(e))
        assert back[0] == 0.0
        assert np.allclose(eu.euler_to_matrix(back), eu.euler_to_matrix(e), atol=1e-9)


def test_rates_invert_slide_body_rate_formula(rng):
    for _ in range(30):
        e = rng.uniform([-3, -1.4, -3], [3, 1.4, 3])
        ed = rng.normal(size=3)
        w = eu.body_rates_from_euler_rates(e, ed)
        assert np.allclose(eu.euler_rates(e, w), ed, atol=1e-10)


def test_rates_agree_with_quaternion_integration():
    w = np.array([0.2, -0.3, 0.5])
    e0 = np.array([0.1, 0.2, -0.4])
    sol_e = solve_ivp(lambda t, e: eu.euler_rates(e, w), (0, 2), e0, rtol=1e-11, atol=1e-12)
    sol_q = solve_ivp(lambda t, q: quat_derivative(q, w), (0, 2), eu.euler_to_quat(e0),
                      rtol=1e-11, atol=1e-12)
    q_end = sol_q.y[:, -1] / np.linalg.norm(sol_q.y[:, -1])
    assert quat_angle_between(eu.euler_to_quat(sol_e.y[:, -1]), q_end) < 1e-8


def test_singularity_detected_and_growing():
    with pytest.raises(eu.EulerSingularityError, match='singular'):
        eu.euler_rate_matrix([0.0, math.pi / 2, 0.0])
    assert eu.is_near_singular([0.0, math.pi / 2 - 1e-8, 0.0])
    assert not eu.is_near_singular([0.0, 1.5, 0.0])
    # Just outside the tolerance the yaw rate grows as 1/cos θ.
    big = eu.euler_rate_matrix([0.0, math.pi / 2 - 1e-4, 0.0])
    assert abs(big[2, 2]) > 9e3
