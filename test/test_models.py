"""Motion and sensor models: Jacobians against central finite differences, integration oracles."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from conftest import random_quaternion
from orientation_estimator.core import conventions as cv
from orientation_estimator.core.kinematics import motion as md
from orientation_estimator.core.kinematics import norm as nm
from orientation_estimator.core.rotation import quat_to_matrix, xi_matrix


def num_jac(f, x, eps=1e-6):
    x = np.asarray(x, dtype=float)
    cols = []
    for i in range(len(x)):
        d = np.zeros_like(x)
        d[i] = eps
        cols.append((f(x + d) - f(x - d)) / (2 * eps))
    return np.stack(cols, axis=1)


def integrate(fun, x0, T, **kw):
    return solve_ivp(fun, (0, T), x0, rtol=1e-12, atol=1e-14, **kw).y[:, -1]


def test_double_integrated_F_is_jacobian_of_integrated_model(rng):
    q, w = random_quaternion(rng), np.array([0.4, -0.8, 1.1])
    x0 = np.r_[q, w]
    for T in (0.01, 0.005):
        F, _ = md.double_integrated_quaternion_discrete(x0, T)
        J = num_jac(lambda x: integrate(lambda t, s: md.double_integrated_quaternion_dynamics(s),
                                        x, T), x0)
        # The slides' first-order F agrees with the exact Jacobian up to O(T²).
        assert np.abs(F - J).max() < 2.0 * T ** 2
        # The 22-state slide's -½S(ω) sign would give an O(T) mismatch.
        F_minus = 2 * np.eye(7) - F
        F_minus[4:, 4:] = np.eye(3)
        assert np.abs(F_minus - J).max() > 20.0 * T ** 2


def test_double_integrated_G_is_noise_response(rng):
    q, w = random_quaternion(rng), np.array([0.2, 0.1, -0.3])
    x0, T = np.r_[q, w], 0.01
    _, G = md.double_integrated_quaternion_discrete(x0, T)

    def end(wdot):
        return integrate(lambda t, s: md.double_integrated_quaternion_dynamics(s, wdot), x0, T)

    J = num_jac(end, np.zeros(3), eps=1e-3)
    assert np.allclose(G[4:], J[4:], atol=1e-12)
    assert np.abs(G[:4] - J[:4]).max() < 0.05 * np.abs(J[:4]).max()
    assert np.allclose(J[:4], T * T / 4 * xi_matrix(q), rtol=0.05, atol=1e-9)


def test_double_integrated_step_keeps_norm(rng):
    x = np.r_[random_quaternion(rng), 3.0, -2.0, 1.0]
    for _ in range(1000):
        x = md.double_integrated_quaternion_step(x, 0.01)
    assert np.linalg.norm(x[:4]) == pytest.approx(1.0, abs=1e-12)


def rigid_state(rng):
    x = np.zeros(cv.RIGID_BODY_STATES)
    x[cv.P], x[cv.V], x[cv.A] = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
    x[cv.Q] = random_quaternion(rng)
    x[cv.W] = rng.normal(size=3)
    x[cv.B_ACC], x[cv.B_GYRO] = 0.1 * rng.normal(size=3), 0.01 * rng.normal(size=3)
    return x


def test_rigid_body_layout():
    sizes = [s.stop - s.start for s in (cv.P, cv.V, cv.A, cv.Q, cv.W, cv.B_ACC, cv.B_GYRO)]
    assert sizes == [3, 3, 3, 4, 3, 3, 3] and sum(sizes) == cv.RIGID_BODY_STATES == 22


def test_rigid_body_continuous_jacobian(rng):
    x = rigid_state(rng)
    assert np.allclose(md.rigid_body_jacobian(x), num_jac(md.rigid_body_dynamics, x), atol=1e-8)


def test_rigid_body_discrete_step_and_jacobian(rng):
    x, T = rigid_state(rng), 0.01
    xn, F, Qd = md.rigid_body_discrete(x, T, 1.0, 0.5, 1e-4, 1e-6)
    exact = integrate(lambda t, s: md.rigid_body_dynamics(s), x, T)
    assert np.allclose(xn, exact, atol=1e-11)
    J = num_jac(lambda s: md.rigid_body_discrete(s, T, 1, 1, 1, 1)[0], x)
    assert np.abs(F - J).max() < 2 * T ** 2
    assert np.allclose(Qd, Qd.T) and np.linalg.eigvalsh(Qd).min() > -1e-18


def test_rigid_body_process_noise_matches_van_loan(rng):
    from orientation_estimator.core.kinematics.discretize import van_loan
    x, T = rigid_state(rng), 0.01
    dens = (2.0, 0.7, 3e-4, 2e-6)
    _, _, Qd = md.rigid_body_discrete(x, T, *dens)
    Qc = np.diag(np.repeat(dens, 3))
    _, Qv = van_loan(md.rigid_body_jacobian(x), md.rigid_body_noise_input(), Qc, T)
    scale = np.sqrt(np.outer(np.diag(Qv), np.diag(Qv))) + 1e-30
    assert np.abs((Qd - Qv) / scale).max() < 0.02


def test_sensor_models_at_rest_enu():
    g_w = np.array([0.0, 0.0, -cv.GRAVITY])
    y = md.accelerometer_model([1, 0, 0, 0], np.zeros(3), np.zeros(3), g_w)
    assert np.allclose(y, [0, 0, cv.GRAVITY])       # REP-145: +g up at rest
    # Upside down (180° about x): the accelerometer reads -g along body z.
    y = md.accelerometer_model([0, 1, 0, 0], np.zeros(3), np.zeros(3), g_w)
    assert np.allclose(y, [0, 0, -cv.GRAVITY])
    # Yawed +90°: north (world +y) appears along body -x... no: along body +x is east→north.
    m_w = np.array([0.0, 20e-6, -40e-6])
    y = md.magnetometer_model([np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)], m_w, np.zeros(3))
    assert np.allclose(y, [20e-6, 0, -40e-6])
    assert np.allclose(md.gyroscope_model([1, 2, 3], [0.1, 0, 0]), [1.1, 2, 3])


def test_rotate_transpose_jacobian(rng):
    q, v = random_quaternion(rng), rng.normal(size=3)
    J = md.rotate_transpose_jacobian(q, v)
    assert np.allclose(J, num_jac(lambda s: quat_to_matrix(s).T @ v, q), atol=1e-8)


def test_rigid_body_measurement_jacobian(rng):
    x = rigid_state(rng)
    g_w, m_w = np.array([0, 0, -9.81]), np.array([0, 2e-5, -4e-5])
    _, H = md.rigid_body_measurement(x, g_w, m_w)
    Jn = num_jac(lambda s: md.rigid_body_measurement(s, g_w, m_w)[0], x)
    assert np.allclose(H, Jn, atol=1e-7)


def test_projection_normalises_and_removes_radial_variance(rng):
    x = rigid_state(rng)
    x[cv.Q] *= 1.3
    P = np.eye(22) * 0.01
    xn, Pn = nm.project_quaternion(x, P)
    q = xn[cv.Q]
    assert np.linalg.norm(q) == pytest.approx(1.0)
    assert q @ Pn[cv.Q, cv.Q] @ q == pytest.approx(0.0, abs=1e-15)
    assert np.linalg.eigvalsh(Pn).min() > -1e-15


def test_virtual_measurement_pulls_norm_to_one(rng):
    x = np.r_[random_quaternion(rng) * 1.01, 0.0, 0.0, 0.0]
    P = np.eye(7) * 1e-2
    x, P = nm.norm_virtual_measurement(x, P, r=1e-9, qslice=slice(0, 4))
    # One Gauss-Newton step on |q|² = 1: the 1% norm error drops to second order ...
    assert abs(np.linalg.norm(x[:4]) - 1.0) < 1e-4
    # ... and the variance along q collapses to about r / 4.
    q = x[:4] / np.linalg.norm(x[:4])
    assert q @ P[:4, :4] @ q < 1e-8
    assert np.linalg.eigvalsh(P).min() > -1e-12
    assert np.allclose(P[4:, 4:], 1e-2 * np.eye(3))
