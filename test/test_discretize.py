"""LTI discretisation against scipy.signal.cont2discrete and numerical integration."""

import numpy as np
from scipy.integrate import quad_vec, solve_ivp
from scipy.linalg import expm
from scipy.signal import cont2discrete

from orientation_estimator.core.kinematics.discretize import c2d_foh, c2d_zoh, van_loan

A = np.array([[0.0, 1.0, 0.0], [-2.0, -0.3, 1.0], [0.0, 0.0, -0.5]])
B = np.array([[0.0, 0.0], [1.0, 0.0], [0.5, 1.0]])
T = 0.2


def test_zoh_matches_scipy():
    F, G = c2d_zoh(A, B, T)
    Fs, Gs, *_ = cont2discrete((A, B, np.eye(3), np.zeros((3, 2))), T, method='zoh')
    assert np.allclose(F, Fs, atol=1e-13) and np.allclose(G, Gs, atol=1e-13)


def test_zoh_matches_integral():
    _, G = c2d_zoh(A, B, T)
    integral, _ = quad_vec(lambda tau: expm(A * tau) @ B, 0, T, epsabs=1e-13)
    assert np.allclose(G, integral, atol=1e-11)


def test_foh_matches_integration_with_linear_input(rng):
    F, G0, G1 = c2d_foh(A, B, T)
    x0, u0, u1 = rng.normal(size=3), rng.normal(size=2), rng.normal(size=2)

    def f(t, x):
        return A @ x + B @ (u0 + (u1 - u0) * t / T)

    x1 = solve_ivp(f, (0, T), x0, rtol=1e-12, atol=1e-13).y[:, -1]
    assert np.allclose(F @ x0 + G0 @ u0 + G1 @ u1, x1, atol=1e-10)


def test_foh_matches_scipy_state_shift():
    # scipy's FOH uses the shifted state ξ = x - G1 u, which gives Bd = G0 + F G1.
    F, G0, G1 = c2d_foh(A, B, T)
    Fs, Bs, *_ = cont2discrete((A, B, np.eye(3), np.zeros((3, 2))), T, method='foh')
    assert np.allclose(Fs, F, atol=1e-13)
    assert np.allclose(Bs, G0 + F @ G1, atol=1e-12)


def test_van_loan_matches_integral():
    Gn = np.array([[0.0], [1.0], [0.3]])
    Qc = np.array([[0.7]])
    F, Qd = van_loan(A, Gn, Qc, T)
    integral, _ = quad_vec(lambda tau: expm(A * tau) @ Gn @ Qc @ Gn.T @ expm(A.T * tau), 0, T,
                           epsabs=1e-14)
    assert np.allclose(F, expm(A * T), atol=1e-13)
    assert np.allclose(Qd, integral, atol=1e-12)
    assert np.all(np.linalg.eigvalsh(Qd) > -1e-15)


def test_van_loan_double_integrator_closed_form():
    Ai = np.array([[0.0, 1.0], [0.0, 0.0]])
    _, Qd = van_loan(Ai, [[0.0], [1.0]], [[2.0]], 0.5)
    t = 0.5
    assert np.allclose(Qd, 2.0 * np.array([[t ** 3 / 3, t ** 2 / 2], [t ** 2 / 2, t]]), atol=1e-14)
