"""The generated straight-line covariance code against numpy, on random SPD matrices."""

import numpy as np
import pytest

from orientation_estimator.core.codegen import gen_heading, gen_sequence, packed_index
from orientation_estimator.core.models.orientation_rate import OrientationRateEKF

N = 9
IDX = packed_index(N)


def pack(P):
    return tuple(float(P[i, j]) for i in range(N) for j in range(i, N))


def unpack(p):
    return np.array([[p[IDX[i][j]] for j in range(N)] for i in range(N)])


@pytest.fixture
def P():
    A = np.random.default_rng(1).normal(size=(N, N))
    return A @ A.T + N * np.eye(N)


def test_predict_is_F_P_Ft_plus_Q(P):
    # The generated prediction F (P + Q̃) Fᵀ (Q̃ diagonal on ω, b) equals F P Fᵀ + Q with the
    # rotational noise Q = [σ²T³ I, σ²T² R; σ²T² Rᵀ, σ²T I] (plus the bias random walk).
    rng = np.random.default_rng(2)
    R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    dt, sa, qb = 0.004, 900.0, 1e-9
    F = np.eye(N)
    F[0:3, 3:6] = dt * R
    Q = np.zeros((N, N))
    Q[0:3, 0:3] = sa * dt ** 3 * np.eye(3)
    Q[0:3, 3:6], Q[3:6, 0:3] = sa * dt ** 2 * R, sa * dt ** 2 * R.T
    Q[3:6, 3:6] = sa * dt * np.eye(3)
    Q[6:9, 6:9] = qb * np.eye(3)
    fn = gen_sequence(N, 'predict_only', [], predict=((0, 1, 2), (3, 4, 5), range(3, 9)))
    got, D = fn(pack(P), (0.0,) * N, (), 1.0, tuple(R.ravel()), dt,
                (sa * dt,) * 3 + (qb,) * 3)
    assert np.allclose(unpack(got), F @ P @ F.T + Q, rtol=1e-12, atol=1e-12)
    assert D == (0.0,) * N


@pytest.mark.parametrize('cols', [(0,), (4,), (3, 6), (5, 8)])
def test_scalar_update_is_the_kalman_update(P, cols):
    H = np.zeros((1, N))
    H[0, list(cols)] = 1.0
    r, z = 0.3, 0.2
    S = H @ P @ H.T + r
    K = P @ H.T / S
    D = tuple(np.random.default_rng(3).normal(size=N) * 0.01)
    y = z + H[0] @ np.array(D)                      # the innovation before the correction D
    Pn, Dn = gen_sequence(N, 'one', [cols])(pack(P), D, (y,), r)
    assert np.allclose(unpack(Pn), P - K @ H @ P, rtol=1e-12, atol=1e-12)
    assert np.allclose(np.array(Dn), np.array(D) + (K * z).ravel())


def test_a_sequence_equals_the_stacked_update(P):
    rows = [(3, 6), (4, 7), (5, 8), (0,), (1,)]
    H = np.zeros((5, N))
    for j, cols in enumerate(rows):
        H[j, list(cols)] = 1.0
    r = 0.02
    z = np.array([0.1, -0.05, 0.02, 0.01, -0.03])
    S = H @ P @ H.T + r * np.eye(5)
    K = P @ H.T @ np.linalg.inv(S)
    Pn, Dn = gen_sequence(N, 'five', rows)(pack(P), (0.0,) * N, tuple(z), r)
    assert np.allclose(unpack(Pn), P - K @ H @ P, rtol=1e-10, atol=1e-12)
    assert np.allclose(Dn, K @ z, rtol=1e-10, atol=1e-12)


def test_heading_update_is_the_joseph_form_of_the_schmidt_gain(P):
    jx, jy, r = 0.4, -2.1, 0.05
    H = np.zeros((1, N))
    H[0, :3] = (jx, jy, 1.0)
    prior, fuse = gen_heading(N, consider=(0, 1))
    h, hph = prior(pack(P), jx, jy)
    assert np.allclose(h, (P @ H.T).ravel()) and np.isclose(hph, (H @ P @ H.T).item())
    S = hph + r
    K = (P @ H.T / S).ravel()
    K[:2] = 0.0                                     # the tilt is considered, not corrected
    IKH = np.eye(N) - np.outer(K, H)
    joseph = IKH @ P @ IKH.T + r * np.outer(K, K)
    assert np.allclose(unpack(fuse(pack(P), h, 1.0 / S)), joseph, rtol=1e-12, atol=1e-12)


def test_rate_filter_covariance_stays_symmetric_positive_definite():
    from orientation_estimator.core import EkfParams, run_batch
    from orientation_estimator.tools.sim import SimConfig, simulate
    rec = simulate(SimConfig(duration=10.0, seed=9))
    f = OrientationRateEKF(EkfParams(model='orientation_rate'))
    run_batch(f.params, rec.t, rec.gyr, rec.acc, rec.t, rec.mag, ekf=f)
    C = f.full_covariance()
    assert np.allclose(C, C.T) and np.linalg.eigvalsh(C).min() > 0
    assert np.allclose(f.rate_covariance(), C[3:6, 3:6])
