"""The filters' own F and H against central finite differences of the models they implement.

The oracle is the nonlinear model written here with scipy's rotations: the one-step map of the
error state (``q_true = Exp(δθ_w) ⊗ q``, the rate held over the step, the exact ZOH of the
translation) and the sensor models. The filters' matrices are read where they are used:
``rigid_body``'s ``F`` and ``Hᵀ`` (written by flat index from ``R_wb``) at its update, and
``orientation_rate``'s generated straight-line code by probing it with basis covariances.
"""

import numpy as np
import pytest
from scipy.linalg import expm
from scipy.spatial.transform import Rotation

from orientation_estimator.core import EkfParams, Status, make_filter
from orientation_estimator.core.codegen import packed_index
from orientation_estimator.core.frontend import FrontEnd
from orientation_estimator.core.models import orientation_rate as rate
from orientation_estimator.core.rotation import rotation_rows
from orientation_estimator.tools.sim import SimConfig, simulate

G = 9.80665


def rot(q):
    """Return the scipy rotation of ``q = [w, x, y, z]``."""
    return Rotation.from_quat([q[1], q[2], q[3], q[0]])


def jacobian(fn, n, h=1e-6):
    """Central differences of ``fn`` (R^n → R^m) at 0."""
    cols = []
    for j in range(n):
        e = np.zeros(n)
        e[j] = h
        cols.append((fn(e) - fn(-e)) / (2 * h))
    return np.array(cols).T


def rotation_step(q_next, w, dt):
    """Return the map ``(δθ, δω) ↦ δθ'`` of one step with the rate held (ω, rad/s)."""
    r_next = rot(q_next)
    r_k = r_next * Rotation.from_rotvec(np.asarray(w) * dt).inv()

    def step(dth, dw):
        r_true = Rotation.from_rotvec(dth) * r_k * Rotation.from_rotvec((w + dw) * dt)
        return (r_true * r_next.inv()).as_rotvec()
    return step


@pytest.fixture(scope='module')
def rigid_update():
    """Run rigid_body on simulated motion; capture F, Hᵀ and the state of one update."""
    p = EkfParams(model='rigid_body', use_mag=False)
    f = make_filter(p)
    rec = simulate(SimConfig(duration=8.0, seed=11, translation=0.5))
    seen = []
    orig = f._update

    def spy(HT, z, r, gate=0.0, gated=slice(0, 0)):
        s = f.state
        seen.append((f._F.copy(), HT.copy(), list(s.q), list(s.omega), list(s.x),
                     f.dt_cached, f.front.state.at_rest))
        return orig(HT, z, r, gate, gated)

    f._update = spy
    for k in range(len(rec.t)):
        f.update_imu(rec.t[k], rec.gyr[k], rec.acc[k])
    moving = [c for c in seen if not c[6] and np.linalg.norm(c[3]) > 0.3]
    assert f.aligned and moving
    return p, moving[-1]


def test_rigid_body_F_is_the_derivative_of_its_one_step_map(rigid_update):
    p, (F, _, q, w, x, dt, _) = rigid_update
    w = np.array(w)
    step = rotation_step(q, w, dt)
    tau_a, tau_v = p.acc_time_constant, p.velocity_time_constant
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0],
                  [0.0, -1.0 / (tau_a * tau_v), -1.0 / tau_a]])
    F3 = expm(A * dt)                                    # exact ZOH of p, v, a per axis
    pva = np.reshape(x[:9], (3, 3))                      # rows p, v, a; columns x, y, z

    def one_step(d):
        out = np.empty(21)
        out[0:3] = step(d[0:3], d[3:6])
        out[3:9] = d[3:9]                                # rate held, bias random walk
        out[9:18] = (F3 @ (pva + np.reshape(d[9:18], (3, 3))) - F3 @ pva).ravel()
        out[18:21] = d[18:21]
        return out

    J = jacobian(one_step, 21)
    # The filter's F is second order in ω dt (δθ' = δθ + T R_wb(mid-step) δω): the exact map
    # differs by about T·|ω T|²/24 in that block (with R_wb at the step's end: T·|ω T|/2);
    # elsewhere they agree to rounding.
    tol = np.full((21, 21), 1e-8)
    tol[0:3, 3:6] = dt * (np.linalg.norm(w) * dt) ** 2 / 10
    assert np.all(np.abs(F - J) <= tol), np.abs(F - J).max()
    assert np.abs(F[0:3, 3:6]).max() > 100 * tol[0, 3]          # the block is not trivial


def test_rigid_body_H_is_the_derivative_of_its_sensor_models(rigid_update):
    _, (_, HT, q, w, x, _, _) = rigid_update
    H = HT.T
    assert H.shape == (6, 21)                            # gyroscope and accelerometer, moving
    r_est = rot(q)
    a, b_acc = np.array(x[6:9]), np.array(x[9:12])
    g_w = np.array([0.0, 0.0, -G])

    def sensors(d):
        r_true = Rotation.from_rotvec(d[0:3]) * r_est
        y_gyr = np.array(w) + d[3:6] + d[6:9]            # ω + b_g (the nominal b_g cancels)
        y_acc = r_true.inv().apply(a + d[15:18] - g_w) + b_acc + d[18:21]
        return np.concatenate((y_gyr, y_acc))

    J = jacobian(sensors, 21)
    # By design the accelerometer gives no heading (θ_z column 0, see rigid_body.update_imu).
    assert np.abs(J[3:6, 2]).max() > 1e-3 and np.all(H[3:6, 2] == 0.0)
    J[3:6, 2] = 0.0
    assert np.allclose(H, J, rtol=0, atol=1e-7), np.abs(H - J).max()


N = rate.ERROR_STATES
IDX = packed_index(N)


def pack(P):
    return tuple(float(P[i, j]) for i in range(N) for j in range(i, N))


def unpack(p):
    return np.array([[p[IDX[i][j]] for j in range(N)] for i in range(N)])


def generated_F(R, dt):
    """Read ``F`` out of the generated prediction: ``F (e_j e_kᵀ + e_k e_jᵀ) Fᵀ``, column k.

    The gyroscope rows that follow in the same function are silenced by a huge variance.
    """
    Rw = tuple(R.ravel())
    k = 8                                                 # a state F leaves alone
    E = np.zeros((N, N))
    E[k, k] = 1.0
    Pk, _ = rate._predict_gyro(pack(E), (0.0,) * N, (0.0,) * 3, 1e300, Rw, dt, (0.0,) * 6)
    assert np.array_equal(unpack(Pk), E)                  # f_k = e_k
    F = np.eye(N)
    for j in range(N):
        if j == k:
            continue
        E = np.zeros((N, N))
        E[j, k] = E[k, j] = 1.0
        Pj, _ = rate._predict_gyro(pack(E), (0.0,) * N, (0.0,) * 3, 1e300, Rw, dt, (0.0,) * 6)
        col = unpack(Pj)[:, k].copy()                     # f_j + e_k F[k, j]
        col[k] /= 2.0
        F[:, j] = col
    return F


def generated_H(fn, rows, y_len, extra=()):
    """Read each row ``H_j`` of a generated update: with ``P = I``, ``D = H_jᵀ / (|H_j|² + 1)``."""
    out = []
    for j in range(rows):
        y = [0.0] * y_len
        y[j] = 1.0
        _, D = fn(pack(np.eye(N)), (0.0,) * N, tuple(y), 1.0, *extra)
        out.append(np.array(D))
    return out


def test_orientation_rate_generated_F_is_the_derivative_of_its_one_step_map():
    rng = np.random.default_rng(3)
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, dt = np.array([0.8, -1.1, 0.5]) * 8, 0.025     # fast rotation at 40 Hz: |ω T| = 0.3
    mid = rot(q) * Rotation.from_rotvec(-0.5 * w * dt)   # the filter passes R_wb at mid-step
    F = generated_F(mid.as_matrix(), dt)
    step = rotation_step(q, w, dt)

    def one_step(d):
        return np.concatenate((step(d[0:3], d[3:6]), d[3:9]))

    J = jacobian(one_step, N)
    tol = np.full((N, N), 1e-8)
    tol[0:3, 3:6] = dt * (np.linalg.norm(w) * dt) ** 2 / 10      # see the rigid_body test
    assert np.all(np.abs(F - J) <= tol), np.abs(F - J).max()
    assert np.abs(F[0:3, 3:6]).max() > 100 * tol[0, 3]


def test_orientation_rate_generated_H_are_the_derivatives_of_its_sensor_models():
    # Gyroscope y = ω + b_g (rows after the prediction, here with F = I: R = 0).
    no_rotation = ((0.0,) * 9, 0.004, (0.0,) * 6)
    J = jacobian(lambda d: d[3:6] + d[6:9], N)
    for row, D in zip(J, generated_H(rate._predict_gyro, 3, 3, no_rotation)):
        assert np.array_equal(D * (row @ row + 1.0), row)
    # Zero-rate pseudo-measurement at rest: y = ω.
    J = jacobian(lambda d: d[3:6], N)
    for row, D in zip(J, generated_H(rate._still, 3, 3)):
        assert np.array_equal(D * (row @ row + 1.0), row)
    # Tilt: the front end's innovation (world x/y) as a function of the attitude error.
    rng = np.random.default_rng(4)
    q = rng.normal(size=4)
    r_true = rot(q / np.linalg.norm(q))
    fe = FrontEnd(EkfParams(acc_lowpass_tau=0.0))
    fe.state.status = Status.RUNNING
    acc = r_true.inv().apply([0.0, 0.0, G])               # at rest: specific force +g up

    def tilt(d):
        r_est = Rotation.from_rotvec(d[0:3]).inv() * r_true     # q_true = Exp(δθ) ⊗ q_est
        R = r_est.as_matrix()
        z0, z1, _ = fe.tilt_innovation(0.01, False, float(acc @ acc), *acc, *R.ravel())
        return np.array([z0, z1])

    J = jacobian(tilt, N)
    assert np.allclose(J[:, 0:2], np.eye(2), atol=1e-7) and np.allclose(J[:, 2:], 0, atol=1e-7)
    for row, D in zip(np.round(J), generated_H(rate._tilt, 2, 2)):
        assert np.array_equal(D * (row @ row + 1.0), row)


def test_rotation_rows_agree_with_scipy():
    q = np.array([0.3, -0.5, 0.7, 0.4])
    q /= np.linalg.norm(q)
    assert np.allclose(np.reshape(rotation_rows(*q), (3, 3)), rot(q).as_matrix(), atol=1e-15)
