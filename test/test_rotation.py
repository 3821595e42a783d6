"""Quaternion algebra against scipy's Rotation, an independent implementation."""

import math

import numpy as np
import pytest
from scipy.linalg import expm
from scipy.spatial.transform import Rotation

from conftest import random_quaternion
from orientation_estimator.core import rotation as qm


def to_scipy(q):
    return Rotation.from_quat([q[1], q[2], q[3], q[0]])


def test_product_matches_composition(rng):
    for _ in range(50):
        p, q = random_quaternion(rng), random_quaternion(rng)
        expected = (to_scipy(p) * to_scipy(q)).as_matrix()
        assert np.allclose(qm.quat_to_matrix(qm.quat_mul(p, q)), expected, atol=1e-12)


def test_hamilton_units():
    i, j, k = np.eye(4)[1], np.eye(4)[2], np.eye(4)[3]
    assert np.allclose(qm.quat_mul(i, j), k)
    assert np.allclose(qm.quat_mul(j, i), -k)
    assert np.allclose(qm.quat_mul(i, i), [-1, 0, 0, 0])


def test_matrix_is_body_to_world(rng):
    # The slides' Q(q) equals scipy's active rotation matrix: R_wb for q_wb.
    for _ in range(50):
        q = random_quaternion(rng)
        assert np.allclose(qm.quat_to_matrix(q), to_scipy(q).as_matrix(), atol=1e-12)
        v = rng.normal(size=3)
        assert np.allclose(qm.quat_rotate(q, v), to_scipy(q).apply(v), atol=1e-12)


def test_yaw_90_maps_body_x_to_north():
    q = qm.quat_from_axis_angle([0, 0, 1], math.pi / 2)
    assert np.allclose(qm.quat_rotate(q, [1, 0, 0]), [0, 1, 0], atol=1e-15)


def test_matrix_roundtrip(rng):
    for _ in range(100):
        q = qm.quat_canonical(random_quaternion(rng))
        assert np.allclose(qm.quat_from_matrix(qm.quat_to_matrix(q)), q, atol=1e-12)
    for ang in (math.pi, math.pi - 1e-9):   # near-π branches of Shepperd's method
        for axis in np.eye(3):
            q = qm.quat_from_axis_angle(axis, ang)
            assert qm.quat_angle_between(qm.quat_from_matrix(qm.quat_to_matrix(q)), q) < 1e-7


def test_conjugate_is_inverse(rng):
    q = random_quaternion(rng)
    assert np.allclose(qm.quat_mul(q, qm.quat_conj(q)), [1, 0, 0, 0], atol=1e-15)


def test_exp_log_rotvec(rng):
    for scale in (1e-12, 1e-6, 0.3, 3.0):
        r = rng.normal(size=3)
        r *= scale / np.linalg.norm(r)
        q = qm.quat_from_rotvec(r)
        sq = Rotation.from_rotvec(r).as_quat()
        assert qm.quat_angle_between(q, [sq[3], sq[0], sq[1], sq[2]]) < 1e-7
        assert np.allclose(qm.quat_to_rotvec(q), r, rtol=1e-9, atol=1e-15)
        assert np.allclose(qm.quat_exp(qm.quat_log(q)), q, atol=1e-14)


def test_axis_angle_slide_form():
    axis, angle = np.array([0.0, 0.6, 0.8]), 1.2
    q = qm.quat_from_axis_angle(axis, angle)
    assert np.allclose(q, [math.cos(0.6), 0, 0.6 * math.sin(0.6), 0.8 * math.sin(0.6)])
    a2, ang2 = qm.quat_to_axis_angle(q)
    assert np.allclose(a2, axis) and ang2 == pytest.approx(angle)
    with pytest.raises(ValueError):
        qm.quat_from_axis_angle([0, 0, 0], 1.0)


def test_normalize_rejects_zero_and_nan():
    with pytest.raises(ValueError):
        qm.quat_normalize([0, 0, 0, 0])
    with pytest.raises(ValueError):
        qm.quat_normalize([math.nan, 0, 0, 1])


def test_S_and_Sbar_identity_and_product(rng):
    for _ in range(20):
        q, w = random_quaternion(rng), rng.normal(size=3)
        assert np.allclose(qm.omega_matrix(w) @ q, qm.xi_matrix(q) @ w, atol=1e-14)
        assert np.allclose(qm.omega_matrix(w) @ q, qm.quat_mul(q, np.r_[0.0, w]), atol=1e-14)
        assert np.allclose(qm.omega_matrix(w), -qm.omega_matrix(w).T)


def test_zoh_step_equals_expm(rng):
    for rate in (0.0, 1e-10, 1e-3, 1.0, 30.0, 400.0):   # 400 rad/s · 0.01 s: large ωT
        w = rng.normal(size=3)
        w *= rate / max(np.linalg.norm(w), 1e-300)
        q = random_quaternion(rng)
        T = 0.01
        expected = expm(0.5 * qm.omega_matrix(w) * T) @ q
        got = qm.quat_zoh_step(q, w, T)
        assert np.allclose(got, expected, atol=1e-13)
        assert np.linalg.norm(got) == pytest.approx(1.0, abs=1e-14)
        assert np.allclose(got, qm.quat_mul(q, qm.quat_from_rotvec(w * T)), atol=1e-13)


def test_first_order_step_error_is_second_order(rng):
    q, w = random_quaternion(rng), np.array([1.0, -2.0, 0.5])
    errs = []
    for T in (1e-2, 5e-3):
        errs.append(np.linalg.norm(qm.quat_euler_step(q, w, T) - qm.quat_zoh_step(q, w, T)))
    assert errs[0] / errs[1] == pytest.approx(4.0, rel=0.05)
    # Norm growth as documented.
    T = 0.01
    n = np.linalg.norm(qm.quat_euler_step(q, w, T))
    assert n == pytest.approx(math.sqrt(1 + (T * np.linalg.norm(w) / 2) ** 2), rel=1e-12)


def test_integrating_body_rate_matches_scipy():
    # A body rotating about its own x axis while yawed: q̇ = ½ q ⊗ ω_b (right product).
    q0 = qm.quat_from_axis_angle([0, 0, 1], 0.7)
    w, T = np.array([0.3, 0.0, 0.0]), 0.001
    q = q0
    for _ in range(1000):
        q = qm.quat_zoh_step(q, w, T)
    expected = Rotation.from_quat([q0[1], q0[2], q0[3], q0[0]]) * Rotation.from_rotvec(w * 1.0)
    e = expected.as_quat()
    assert qm.quat_angle_between(q, [e[3], e[0], e[1], e[2]]) < 1e-10


# --- the hot paths' inlined copies, held against this module ----------------------------------

def _aligned_orientation_filter(**kw):
    from orientation_estimator.core import EkfParams
    from orientation_estimator.core.models.orientation import OrientationEKF
    f = OrientationEKF(EkfParams(rest_min_duration=100.0, **kw))     # no bias read-off
    q = qm.quat_from_axis_angle([0.3, -0.5, 0.8], 1.1)
    acc = qm.quat_to_matrix(q).T @ np.array([0.0, 0.0, 9.80665])
    for k in range(300):
        f.update_imu(0.005 * k, [0.0, 0.0, 0.0], acc)
    return f, acc


def test_orientation_models_inlined_zoh_step_is_zoh_step():
    f, _ = _aligned_orientation_filter(use_mag=False)
    gyr = [0.7, -1.3, 0.4]
    f.state.q = list(qm.quat_from_axis_angle([0.2, 0.4, -0.9], 2.0))   # every component ≠ 0
    q0, b = list(f.state.q), f.state.b
    t0 = f.front.state.t
    t = t0 + 0.005
    assert f.update_imu(t, gyr, None)                    # gyroscope only: no correction
    w = [g - bi for g, bi in zip(gyr, b)]
    assert f.state.q == list(qm.zoh_step(q0, *w, t - t0))


def test_orientation_models_inlined_rotation_rows_are_rotation_rows():
    f, acc = _aligned_orientation_filter(use_mag=False)
    seen = []
    orig = f.front.tilt_innovation
    f.front.tilt_innovation = lambda *a: seen.append(a[6:]) or orig(*a)
    gyr = [0.7, -1.3, 0.4]
    q0, b = list(f.state.q), f.state.b
    t0 = f.front.state.t
    f.update_imu(t0 + 0.005, gyr, acc)
    q1 = qm.zoh_step(q0, *[g - bi for g, bi in zip(gyr, b)], (t0 + 0.005) - t0)
    assert np.allclose(seen[0], qm.rotation_rows(*q1), rtol=0, atol=1e-15)
    assert np.allclose(np.reshape(seen[0], (3, 3)), qm.quat_to_matrix(q1), rtol=0, atol=1e-15)


def test_front_ends_inlined_field_rotation_is_quat_to_matrix():
    f, _ = _aligned_orientation_filter(mag_reference_time=100.0)
    mag = np.array([12e-6, -20e-6, -41e-6])
    m_w = qm.quat_to_matrix(f.state.q) @ mag
    assert f.update_mag(f.front.state.t, mag)            # the first sample of the reference
    s = f.front.state
    assert math.isclose(s.mag_ref_dip, math.atan2(-m_w[2], math.hypot(m_w[0], m_w[1])),
                        rel_tol=0, abs_tol=1e-15)
    assert math.isclose(s.mag_ref_norm, float(np.linalg.norm(mag)), rel_tol=1e-15)


def test_scalar_and_batch_forms_equal_the_reference(rng):
    from conftest import random_quaternion
    p, q = random_quaternion(rng), random_quaternion(rng)
    assert np.allclose(qm.mul(p, q), qm.quat_mul(p, q), rtol=0, atol=1e-16)
    d = rng.normal(size=3) * 1e-3
    approx = qm.quat_mul(qm.quat_from_rotvec(d), q)
    assert np.allclose(qm.inject(*q, *d), approx / np.linalg.norm(approx), atol=1e-9)
    w = rng.normal(size=3)
    assert np.allclose(qm.zoh_step(q, *w, 0.01), qm.quat_zoh_step(q, w, 0.01), atol=1e-15)
    assert np.allclose(np.reshape(qm.rotation_rows(*q), (3, 3)), qm.quat_to_matrix(q),
                       atol=1e-15)
    assert np.allclose(qm.up_body(q), qm.quat_to_matrix(q)[2], atol=1e-15)
    assert np.allclose(np.array(qm.up_body(np.array([p, q]).T)).T,     # elementwise on arrays
                       [qm.quat_to_matrix(p)[2], qm.quat_to_matrix(q)[2]], atol=1e-15)
    P, Q = np.array([p, q, -p]), np.array([q, p, q])
    assert np.allclose(qm.quat_mul_batch(P, Q), [qm.quat_mul(a, b) for a, b in zip(P, Q)],
                       atol=1e-16)
    assert np.array_equal(qm.quat_conj_batch(P), [qm.quat_conj(a) for a in P])
    a = rng.normal(size=3)
    up = qm.quat_to_matrix(qm.from_up(*a)) @ (a / np.linalg.norm(a))
    assert np.allclose(up, [0.0, 0.0, 1.0], atol=1e-15)
